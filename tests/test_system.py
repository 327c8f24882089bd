"""The system type: its vector field, brackets, batching and input validation."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS, servo_field

import metriplectic as m
from metriplectic.zoo.rigid_body import rigid_body

I = np.array([10.0, 5.0, 1.0])


def test_vector_field_is_the_papers_equation_of_motion(rng):
    for gain in (0.1, -0.1, 0.0, 0.37):
        system = rigid_body(I, gain)
        f = servo_field(I, gain)
        for L in rng.normal(size=(5, 3)):
            np.testing.assert_allclose(system.vector_field(L), f(0, L), rtol=1e-14, atol=1e-15)


def test_brackets_and_time_derivative(rng):
    system = rigid_body(I, 0.1)
    H, S = system.energy_fn, system.entropy_fn

    def A(z, p):
        return jnp.sin(z[0]) * z[1] + z[2] ** 3

    def B(z, p):
        return z[0] * z[2]

    for L in rng.normal(size=(4, 3)):
        # {A, B} = -{B, A}; (A, B) = (B, A)
        assert abs(system.poisson_bracket(L, A, B) + system.poisson_bracket(L, B, A)) < 1e-14
        assert abs(system.metric_bracket(L, A, B) - system.metric_bracket(L, B, A)) < 1e-14
        # dA/dt = <<A, F>> equals grad A . zdot (degeneracies hold for the rigid body)
        gA = np.array([np.cos(L[0]) * L[1], np.sin(L[0]), 3 * L[2] ** 2])
        np.testing.assert_allclose(system.time_derivative(L, A), gA @ system.vector_field(L),
                                   rtol=1e-12, atol=1e-15)
        # H is conserved, S grows: eq. (6)
        scale = np.linalg.norm(system.grad_H(L)) * np.linalg.norm(system.vector_field(L))
        assert abs(system.time_derivative(L, H)) < 10 * EPS * scale
        assert system.time_derivative(L, S) >= 0
        # {S, anything} = 0: a Casimir
        assert abs(system.poisson_bracket(L, S, A)) < 1e-14


def test_batches_are_vmapped(rng):
    system = rigid_body(I, 0.1)
    Ls = rng.normal(size=(2, 4, 3))
    out = system.vector_field(Ls)
    assert out.shape == (2, 4, 3)
    np.testing.assert_allclose(out[1, 2], system.vector_field(Ls[1, 2]), rtol=1e-15)
    assert system.H(Ls).shape == (2, 4)
    assert system.J(Ls).shape == (2, 4, 3, 3)


def test_replace_changes_parameters_and_rejects_unknown_keys():
    system = rigid_body(I, 0.1)
    assert float(system.replace(k=0.3).params["k"]) == 0.3
    with pytest.raises(KeyError, match=r"valid: \['casimir_sign', 'inertia', 'k'\]"):
        system.replace(nope=1.0)
    with pytest.raises(ValueError, match="inertia: expected shape"):
        system.replace(inertia=[1.0, 2.0])


def _toy(J=None, H=None):
    return m.MetriplecticSystem(
        J=J or (lambda z, p: jnp.zeros((2, 2))),
        G=lambda z, p: jnp.zeros((2, 2)),
        H=H or (lambda z, p: z @ z),
        S=lambda z, p: 0.0 * z[0],
        names=("x", "y"),
    )


def test_bad_input_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"J\(z\): expected a square \(2, 2\) matrix"):
        _toy(J=lambda z, p: jnp.zeros((2, 3))).vector_field(jnp.ones(2))
    with pytest.raises(ValueError, match=r"H\(z\): expected a scalar; got shape \(2,\)"):
        _toy(H=lambda z, p: z).vector_field(jnp.ones(2))
    with pytest.raises(ValueError, match=r"state: expected shape \(2,\)"):
        _toy().vector_field(jnp.ones(3))
    with pytest.raises(ValueError, match="z0: every component must be finite"):
        _toy().check_state([1.0, np.nan], "z0")
    with pytest.raises(ValueError, match="names: component names must be unique"):
        m.MetriplecticSystem(J=_toy().poisson_fn, G=_toy().metric_fn, H=_toy().energy_fn,
                             S=_toy().entropy_fn, names=("x", "x"))
    with pytest.raises(TypeError, match="J: expected a function"):
        m.MetriplecticSystem(J=np.eye(2), G=_toy().metric_fn, H=_toy().energy_fn,
                             S=_toy().entropy_fn, names=("x", "y"))


def test_builders():
    Jc = m.canonical_poisson(1, n_extra=1)(jnp.zeros(3), {})
    np.testing.assert_array_equal(Jc, [[0, 1, 0], [-1, 0, 0], [0, 0, 0]])
    L = jnp.array([0.3, -0.2, 0.7])
    J = m.lie_poisson(m.so3_structure_constants())(L, {})
    # {L_i, L_j} = -eps_ijk L_k, so J grad H = L x grad H
    w = jnp.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(J @ w, np.cross(L, w), atol=1e-16)
    G = m.metric_from_energy(lambda z, p: 0.5 * jnp.sum(z**2 / jnp.array([10.0, 5, 1])))(L, {})
    ev = np.linalg.eigvalsh(np.asarray(G))
    assert ev.min() > -1e-15 and np.isclose(ev.max(), np.sum((L / jnp.array([10, 5, 1.0]))**2))
    D = m.direct_sum([(m.canonical_poisson(1), 2), (m.constant_tensor([[0.0]]), 1)])
    np.testing.assert_array_equal(D(jnp.zeros(3), {}), Jc)
    with pytest.raises(ValueError, match="structure_constants: must be antisymmetric"):
        m.lie_poisson(np.ones((3, 3, 3)))
    c = m.se3_structure_constants()
    assert np.allclose(c, -np.transpose(c, (1, 0, 2)))


# ---------------------------------------------------- the system type against a damped oscillator
# The reference is a damped oscillator with a thermal reservoir, written out by hand:
# z = (q, p, s), H = (q^2 + p^2)/2 + s, S = s, J canonical with s a Casimir slot and
# G = gamma [[0, 0, 0], [0, 1, -p], [0, -p, p^2]], which annihilates grad H = (q, p, 1) and is
# positive semi-definite for gamma >= 0. The motion is q' = p, p' = -q - zeta gamma p,
# s' = zeta gamma p^2, and dH/dt = 0 exactly.
GAMMA = 0.7


def _H(z, p):
    return 0.5 * (z[0] ** 2 + z[1] ** 2) + z[2]


def _S(z, p):
    return z[2]


def _G_dense(z, p):
    g = p["gamma"]
    return g * jnp.array([[0.0, 0.0, 0.0], [0.0, 1.0, -z[1]], [0.0, -z[1], z[1] ** 2]])


def _G_mv(z, v, p):
    return _G_dense(z, p) @ v


def _oscillator(zeta=2.5, matrix_free=False, J=True, G=True):
    metric = m.Operator(_G_mv) if matrix_free else _G_dense
    return m.MetriplecticSystem(
        J=m.canonical_poisson(1, n_extra=1) if J else None,
        G=metric if G else None,
        H=_H, S=_S, names=("q", "p", "s"), zeta=zeta, params={"gamma": GAMMA},
        name="oscillator", description="damped oscillator",
    )


def _closed_form(z, zeta, J=True, G=True):
    q, p, _ = z
    rev = np.array([p, -q, 0.0]) if J else np.zeros(3)
    irr = zeta * GAMMA * np.array([0.0, -p, p**2]) if G else np.zeros(3)
    return rev + irr


@pytest.mark.parametrize("matrix_free", [False, True])
@pytest.mark.parametrize("zeta", [2.5, 1.0, 0.3])
def test_field_is_the_damped_oscillator(zeta, matrix_free, rng):
    s = _oscillator(zeta, matrix_free)
    for z in rng.normal(size=(3, 3)):
        np.testing.assert_allclose(s.vector_field(z), _closed_form(z, zeta), rtol=0,
                                   atol=4 * EPS * (1 + np.abs(z).max() ** 2))
        np.testing.assert_allclose(s.hamiltonian_field(z), _closed_form(z, zeta, G=False),
                                   rtol=0, atol=4 * EPS)
        np.testing.assert_allclose(s.F(z), _H(z, None) + zeta * z[2], rtol=4 * EPS)
        # H is conserved and S produced at the rate zeta gamma p^2, to round-off
        assert abs(s.time_derivative(z, _H)) < 16 * EPS * (1 + np.abs(z).max() ** 3)
        np.testing.assert_allclose(s.time_derivative(z, _S), zeta * GAMMA * z[1] ** 2,
                                   rtol=1e-14)


def test_brackets_are_the_closed_forms(rng):
    s = _oscillator(matrix_free=True)

    def A(z, p):
        return z[0] ** 2 * z[1]

    def B(z, p):
        return jnp.sin(z[1]) + z[2] * z[0]

    for z in rng.normal(size=(3, 3)):
        q, p, e = z
        gA = np.array([2 * q * p, q**2, 0.0])
        gB = np.array([e, np.cos(p), q])
        Jm = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 0.0]])
        Gm = np.asarray(_G_dense(z, {"gamma": GAMMA}))
        np.testing.assert_allclose(s.poisson_bracket(z, A, B), gA @ Jm @ gB, rtol=1e-13,
                                   atol=1e-15)
        np.testing.assert_allclose(s.metric_bracket(z, A, B), gA @ Gm @ gB, rtol=1e-13,
                                   atol=1e-15)
        np.testing.assert_allclose(s.metriplectic_bracket(z, A, B), gA @ (Jm + Gm) @ gB,
                                   rtol=1e-13, atol=1e-15)
    assert s.energy_observable() is _H and s.entropy_observable() is _S


def test_absent_parts_contribute_exact_zeros(rng):
    z = rng.normal(size=3)
    v = rng.normal(size=(2, 3))
    no_g = _oscillator(G=False)
    assert no_g.has_poisson and not no_g.has_metric and no_g.has_dense
    np.testing.assert_array_equal(no_g.apply_G(z, v), np.zeros((2, 3)))
    np.testing.assert_array_equal(no_g.G(z), np.zeros((3, 3)))
    np.testing.assert_allclose(no_g.vector_field(z), _closed_form(z, 2.5, G=False), atol=EPS)
    no_j = _oscillator(J=False)
    assert not no_j.has_poisson and no_j.has_metric
    np.testing.assert_array_equal(no_j.apply_J(z, v), np.zeros((2, 3)))
    np.testing.assert_array_equal(no_j.J(z), np.zeros((3, 3)))
    np.testing.assert_allclose(no_j.vector_field(z), _closed_form(z, 2.5, J=False), atol=4 * EPS)


def test_products_broadcast_and_match_the_matrices(rng):
    dense, free = _oscillator(), _oscillator(matrix_free=True)
    assert dense.has_dense and not free.has_dense
    zs, vs = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    for s in (dense, free):
        out = s.apply_G(zs, vs)
        assert out.shape == (4, 3)
        for z, v, o in zip(zs, vs, out):
            np.testing.assert_allclose(o, np.asarray(_G_dense(z, {"gamma": GAMMA})) @ v,
                                       rtol=1e-14, atol=1e-15)
        # one state against several vectors broadcasts
        np.testing.assert_allclose(s.apply_J(zs[0], vs), vs[:, [1, 0, 2]] * [1, -1, 0],
                                   atol=0)
    with pytest.raises(ValueError, match="G: the system's G is matrix-free.*apply_G"):
        free.G(zs[0])


def test_a_product_of_the_wrong_shape_is_an_error():
    s = m.MetriplecticSystem(J=m.Operator(lambda z, v, p: v[:2], name="Jbad"), G=None, H=_H,
                             S=_S, names=("q", "p", "s"))
    with pytest.raises(ValueError, match=r"Jbad: the product mv\(z, v\) must have the shape "
                                         r"of the state; got \(2,\) for \(3,\)"):
        s.apply_J(np.ones(3), np.ones(3))


def test_parameters_and_zeta_are_float64_and_validated():
    s = _oscillator(zeta=2)
    assert s.zeta.dtype == jnp.float64 and float(s.zeta) == 2.0
    s2 = m.MetriplecticSystem(J=None, G=None, H=_H, S=_S, names=("q", "p", "s"),
                              params={"k": 3, "v": [1, 2]})
    assert s2.params["k"].dtype == jnp.float64 and s2.params["v"].dtype == jnp.float64
    np.testing.assert_array_equal(s2.params["v"], [1.0, 2.0])
    r = s2.replace(k=4)
    assert r.params["k"].dtype == jnp.float64 and float(r.params["k"]) == 4.0
    np.testing.assert_array_equal(r.params["v"], [1.0, 2.0])
    assert float(s2.params["k"]) == 3.0  # the original is unchanged
    base = dict(J=None, G=None, H=_H, S=_S, names=("q", "p", "s"))
    bad = [
        (dict(params=[("k", 1.0)]), ValueError, r"params: expected a dict of named numbers; got "
                                                r"list"),
        (dict(params={"1k": 1.0}), ValueError, r"params: keys must be identifiers; got '1k'"),
        (dict(params={3: 1.0}), ValueError, r"params: keys must be identifiers; got 3"),
        (dict(params={"k": [1.0, np.nan]}), ValueError, r"params\['k'\]: expected finite"),
        (dict(params={"k": np.inf}), ValueError, r"params\['k'\]: expected finite"),
        (dict(params={"k": {}}), ValueError, r"params\['k'\]: expected a number"),
        (dict(zeta=[1.0, 2.0]), ValueError, r"zeta: expected a finite number; got \[1.0, 2.0\]"),
        (dict(zeta=np.nan), ValueError, "zeta: expected a finite number; got nan"),
        (dict(zeta=None), ValueError, "zeta: expected a finite number; got None"),
        (dict(H=3.0), TypeError, r"H: expected a function \(z, params\) -> array; got 3.0"),
        (dict(S="s"), TypeError, r"S: expected a function \(z, params\) -> array; got 's'"),
    ]
    for change, exc, msg in bad:
        with pytest.raises(exc, match=msg):
            m.MetriplecticSystem(**{**base, **change})
    assert m.MetriplecticSystem(**base, params=None).params == {}
    assert (s.name, s.description) == ("oscillator", "damped oscillator")


def test_states_are_checked_and_flattened_for_every_layout(rng):
    s = _oscillator()
    np.testing.assert_array_equal(s.check_state([1, 2, 3]), [1.0, 2.0, 3.0])
    assert s.check_state([[1, 2, 3]] * 2).shape == (2, 3)
    with pytest.raises(ValueError, match=r"z0: expected 3 numbers for the components "
                                         r"\['q', 'p', 's'\]; got 'abc'"):
        s.check_state("abc", "z0")
    with pytest.raises(ValueError, match=r"z0: expected 3 components \['q', 'p', 's'\]; got "
                                         r"shape \(2,\)"):
        s.check_state([1.0, 2.0], "z0")
    with pytest.raises(ValueError, match=r"z0: expected 3 components .*got shape \(\)"):
        s.check_state(1.0, "z0")
    with pytest.raises(ValueError, match=r"state: every component must be finite; "
                                         r"got \[1.0, inf, 3.0\]"):
        s.check_state([1.0, np.inf, 3.0])
    with pytest.raises(ValueError, match=r"state: every component must be finite; got 2 values"):
        s.check_state(np.r_[np.nan, np.ones(13), np.nan].reshape(5, 3))
    with pytest.raises(ValueError, match=r"state: expected shape \(3,\) or \(\.\.\., 3\) for "
                                         r"the components \['q', 'p', 's'\]; got shape \(4,\)"):
        s.vector_field(np.ones(4))
    with pytest.raises(ValueError, match=r"state: expected shape \(3,\).*got shape \(\)"):
        s.vector_field(1.0)

    # a shaped state: structured, flat and batched inputs give the same numbers
    def Hv(v, p):
        return 0.5 * jnp.sum(v**2)

    shaped = m.MetriplecticSystem(J=None, G=m.metric_from_energy(Hv, 1.0), H=Hv,
                                  S=lambda v, p: -jnp.sum(v**4), shape=(3, 2))
    v = rng.normal(size=(3, 2))
    np.testing.assert_array_equal(shaped.check_state(v), v.ravel())
    np.testing.assert_array_equal(shaped.check_state(v.ravel()), v.ravel())
    np.testing.assert_array_equal(shaped.check_state(np.stack([v, v])), np.stack([v.ravel()] * 2))
    np.testing.assert_array_equal(shaped.H(v), shaped.H(v.ravel()))
    np.testing.assert_allclose(shaped.H(v), 0.5 * np.sum(v**2), rtol=4 * EPS)
    np.testing.assert_array_equal(shaped.vector_field(np.stack([v, 2 * v]))[1],
                                  shaped.vector_field(2 * v.ravel()))
    np.testing.assert_array_equal(shaped.unravel(shaped.ravel(v)), v)
    with pytest.raises(ValueError, match=r"state: expected shape \(6,\) or \(\.\.\., 6\) "
                                         r"\(flat coordinates of"):
        shaped.vector_field(np.ones(5))
    with pytest.raises(ValueError, match=r"state: expected numbers; got"):
        shaped.check_state(np.array(["a"] * 6))
    # G = |v|^2 1 - v v^T on flat v: the metric part of the shaped system
    g = v.ravel()
    grad_S = -4 * g**3
    np.testing.assert_allclose(shaped.vector_field(v), (g @ g) * grad_S - g * (g @ grad_S),
                               rtol=1e-13)

    # a dict state: observables and products see the fields
    def Hd(z, p):
        return 0.5 * jnp.sum(z["p"] ** 2) + 0.5 * jnp.sum(z["q"] ** 2)

    d = m.MetriplecticSystem(J=m.Operator(lambda z, w, p: {"q": w["p"], "p": -w["q"]}), G=None,
                             H=Hd, S=lambda z, p: 0.0 * z["q"][0],
                             fields={"q": (2,), "p": (2,)})
    z = {"q": np.array([1.0, 2.0]), "p": np.array([3.0, 4.0])}
    flat = d.check_state(z)
    np.testing.assert_array_equal(d.check_state(flat), flat)
    out = d.unravel(d.vector_field(z))
    np.testing.assert_array_equal(out["q"], z["p"])
    np.testing.assert_array_equal(out["p"], -z["q"])
    np.testing.assert_array_equal(d.vector_field(flat), d.vector_field(z))


def test_repr_names_the_system_its_zeta_and_parameters():
    text = repr(_oscillator(zeta=2.5))
    assert text.startswith("MetriplecticSystem(name='oscillator', state=")
    assert text.endswith("zeta=2.5, params={'gamma': 0.7})")


def test_a_constant_observable_has_vanishing_brackets(rng):
    # an integer-valued constant is still an observable: its gradient, and so every bracket
    # with it, is zero (it is a Casimir and is null for the metric)
    s = _oscillator(matrix_free=True)
    z = rng.normal(size=3)
    for bracket in (s.poisson_bracket, s.metric_bracket, s.metriplectic_bracket):
        assert float(bracket(z, lambda z, p: 1, _H)) == 0.0
        assert float(bracket(z, _S, lambda z, p: 2)) == 0.0
    assert float(s.time_derivative(z, lambda z, p: 3)) == 0.0


def test_integer_tensors_and_observables_are_taken_in_float64():
    s = m.MetriplecticSystem(J=lambda z, p: np.array([[0, 1], [-1, 0]]),
                             G=lambda z, p: np.zeros((2, 2), dtype=int),
                             H=lambda z, p: z @ z, S=lambda z, p: 0.0 * z[0], names=("q", "p"))
    z = np.array([0.5, 2.0])
    for T in (s.J(z), s.G(z)):
        assert T.dtype == jnp.float64
    np.testing.assert_array_equal(s.J(z), [[0.0, 1.0], [-1.0, 0.0]])
    np.testing.assert_array_equal(s.vector_field(z), [4.0, -1.0])  # J grad H, grad H = 2 z


def test_a_single_particle_state_is_not_taken_for_a_batch(rng):
    # shape (1, 3): one particle in three dimensions; its last axis has the length of the flat
    # state, so only the full shape tells a structured state from a batch of flat ones
    def Hv(v, p):
        return 0.5 * jnp.sum(v**2)

    s = m.MetriplecticSystem(J=None, G=m.metric_from_energy(Hv, 1.0), H=Hv,
                             S=lambda v, p: -jnp.sum(v**4), shape=(1, 3))
    v = rng.normal(size=(1, 3))
    assert s.check_state(v).shape == (3,)
    assert s.check_state(np.stack([v] * 4)).shape == (4, 3)
    assert s.check_state(v[0]).shape == (3,)
    assert s.H(v).shape == () and s.vector_field(v).shape == (3,)


def test_state_errors_name_the_argument_for_every_layout():
    def Hv(v, p):
        return 0.5 * jnp.sum(v**2)

    shaped = m.MetriplecticSystem(J=None, G=None, H=Hv, S=Hv, shape=(3, 2))
    with pytest.raises(ValueError, match=r"^z0: "):
        shaped.check_state(np.ones((2, 2)), "z0")
    fields = m.MetriplecticSystem(J=None, G=None, H=lambda z, p: 0.0, S=lambda z, p: 0.0,
                                  fields={"a": (2,), "b": (1,)})
    with pytest.raises(ValueError, match=r"^z0\['a'\]: "):
        fields.check_state({"a": ["x", "y"], "b": [1.0]}, "z0")
    # up to 12 values the message lists them, beyond it counts the non-finite ones
    s = _oscillator()
    with pytest.raises(ValueError, match=r"got \[\[nan, 1.0, 1.0\], .*\]$"):
        s.check_state(np.r_[np.nan, np.ones(11)].reshape(4, 3))
    many = m.MetriplecticSystem(J=None, G=None, H=Hv, S=Hv, names=tuple("abcdefghijklm"))
    with pytest.raises(ValueError, match=r"every component must be finite; got 1 values$"):
        many.check_state(np.r_[np.nan, np.ones(12)])


def test_an_integer_constant_entropy_is_a_purely_hamiltonian_system(rng):
    # S = 0 written as the integer 0: grad S = 0, the motion is J grad H and S(z) is float64
    s = m.MetriplecticSystem(J=m.canonical_poisson(1), G=_G_dense_2, H=lambda z, p: z @ z,
                             S=lambda z, p: 0, names=("q", "p"))
    z = rng.normal(size=2)
    assert s.S(z).dtype == jnp.float64 and float(s.S(z)) == 0.0
    np.testing.assert_array_equal(s.grad_S(z), np.zeros(2))
    np.testing.assert_allclose(s.vector_field(z), [2 * z[1], -2 * z[0]], rtol=4 * EPS)


def _G_dense_2(z, p):
    return jnp.eye(2)
