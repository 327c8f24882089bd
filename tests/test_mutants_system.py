"""The system type against closed forms, written to kill mutants of metriplectic.system.

The reference is a damped oscillator with a thermal reservoir, written out by hand:
z = (q, p, s), H = (q^2 + p^2)/2 + s, S = s, J canonical with s a Casimir slot and
G = gamma [[0, 0, 0], [0, 1, -p], [0, -p, p^2]], which annihilates grad H = (q, p, 1) and is
positive semi-definite for gamma >= 0. The motion is q' = p, p' = -q - zeta gamma p,
s' = zeta gamma p^2, and dH/dt = 0 exactly.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS

import metriplectic as m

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
