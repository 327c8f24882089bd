"""Brackets as operators and shaped states: one core for a 3-component body and a large system;
the tensor builders and the operator type against their closed forms."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS, largest_intermediate

import metriplectic as m
from metriplectic.brackets import _tree_dot
from metriplectic.operators import as_operator

INERTIA = np.array([10.0, 5.0, 1.0])


def _rb_H(z, p):
    return 0.5 * jnp.sum(z**2 / jnp.asarray(INERTIA))


def _builders():
    c_so3 = m.so3_structure_constants()
    return {
        "canonical": (m.canonical_poisson(2, 1), 5),
        "lie-poisson so(3)": (m.lie_poisson(c_so3), 3),
        "lie-poisson se(3)": (m.lie_poisson(m.se3_structure_constants()), 6),
        "metric_from_energy": (m.metric_from_energy(_rb_H, 0.3), 3),
        "constant": (m.constant_tensor(np.arange(16.0).reshape(4, 4)), 4),
        "direct sum": (
            m.direct_sum([(m.lie_poisson(c_so3), 3)] * 3 + [(m.canonical_poisson(1), 2)]), 11
        ),
    }


@pytest.mark.parametrize("name", list(_builders()))
def test_builder_products_equal_their_dense_forms(name, rng):
    op, n = _builders()[name]
    assert isinstance(op, m.Operator) and op.has_dense and op.matrix_free
    for _ in range(3):
        z, v = rng.normal(size=n), rng.normal(size=n)
        dense = np.asarray(op(jnp.asarray(z), {}))
        assert dense.shape == (n, n)
        mv = np.asarray(op.mv(jnp.asarray(z), jnp.asarray(v), {}))
        scale = np.abs(dense) @ np.abs(v)
        assert np.all(np.abs(mv - dense @ v) <= 4 * EPS * scale + 1e-300)


def test_a_wrong_product_is_seen_by_the_same_comparison(rng):
    # negative control for the comparison above: a product off by a transpose is caught
    dense = m.lie_poisson(m.so3_structure_constants())
    broken = m.Operator(lambda z, v, p: dense(z, p).T @ v, dense.dense_fn)
    z, v = rng.normal(size=3), rng.normal(size=3)
    assert np.abs(broken.mv(z, v, {}) - dense(z, {}) @ v).max() > 0.1


def _servo(J, G):
    return m.MetriplecticSystem(J=J, G=G, H=_rb_H, S=lambda z, p: 0.5 * z @ z,
                                names=("L1", "L2", "L3"), zeta=1.0)


def test_matrix_free_system_has_the_same_field_and_refuses_a_dense_request(rng):
    J = m.lie_poisson(m.so3_structure_constants())
    G = m.metric_from_energy(_rb_H, 0.1)
    dense = _servo(J.dense_fn, G.dense_fn)  # today's matrix functions
    free = _servo(m.Operator(J.mv), m.Operator(G.mv))
    L = rng.normal(size=(4, 3))
    np.testing.assert_allclose(free.vector_field(L), dense.vector_field(L), rtol=1e-14,
                               atol=1e-16)
    np.testing.assert_allclose(free.apply_G(L, L[::-1]), np.einsum(
        "bij,bj->bi", dense.G(L), L[::-1]), rtol=1e-13, atol=1e-16)
    with pytest.raises(ValueError, match="matrix-free"):
        free.J(L[0])
    # the same trajectory: the fields differ by round-off, which the adaptive steps carry to
    # the level of the global error (~1e-12 at rtol 1e-13), far below the motion itself
    a = m.integrate(dense, L[0], 20.0, n_save=10)
    b = m.integrate(free, L[0], 20.0, n_save=10)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-11)
    assert np.abs(a.z[-1] - a.z[0]).max() > 0.1


def test_no_poisson_part(rng):
    G = m.metric_from_energy(_rb_H, 0.1)
    s = m.MetriplecticSystem(J=None, G=G, H=_rb_H, S=lambda z, p: 0.5 * z @ z,
                             names=("a", "b", "c"))
    L = rng.normal(size=3)
    assert not s.has_poisson
    np.testing.assert_array_equal(s.hamiltonian_field(L), np.zeros(3))
    np.testing.assert_array_equal(s.J(L), np.zeros((3, 3)))
    # the metric part alone conserves H and raises S
    assert abs(s.time_derivative(L, _rb_H)) < 10 * EPS * np.abs(L).max() ** 2
    assert s.time_derivative(L, s.entropy_fn) > 0




def _so3_blocks(K):
    blocks = [(m.lie_poisson(m.so3_structure_constants()), 3)] * K
    inertia = jnp.tile(jnp.asarray(INERTIA), K)

    def H(z, p):
        return 0.5 * jnp.sum(z**2 / inertia)

    G = m.direct_sum([(m.metric_from_energy(_rb_H, 0.1), 3)] * K)
    return m.MetriplecticSystem(J=m.direct_sum(blocks), G=G, H=H,
                                S=lambda z, p: 0.5 * z @ z, shape=(3 * K,), dims=("dof",))


def test_large_direct_sum_forms_no_square_array(rng):
    K = 2000
    system = _so3_blocks(K)
    n = 3 * K
    z = jnp.asarray(rng.normal(size=n))
    assert largest_intermediate(system.vector_field, z) <= 10 * n  # never n**2
    # block by block it is the 3-component servo-motor
    small = _servo(m.lie_poisson(m.so3_structure_constants()), m.metric_from_energy(_rb_H, 0.1))
    f = np.asarray(system.vector_field(z)).reshape(K, 3)
    np.testing.assert_allclose(f[:5], small.vector_field(np.asarray(z).reshape(K, 3)[:5]),
                               rtol=1e-14, atol=1e-16)


def test_negative_control_for_the_size_probe(rng):
    # a dense request on the same system does form the (n, n) matrix: the probe sees it
    system = _so3_blocks(40)
    z = jnp.asarray(rng.normal(size=120))
    assert largest_intermediate(lambda x: system.J(x) @ x, z) >= 120**2


def test_shaped_particle_state_and_netcdf_axes(tmp_path, rng):
    # N particles in R^2 relaxing under G = k(|grad H|^2 1 - grad H grad H^T), no Poisson part
    N = 7

    def H(v, p):
        return 0.5 * jnp.sum(v**2)

    def S(v, p):
        return -jnp.sum(v**4)  # any entropy; G annihilates grad H

    s = m.MetriplecticSystem(J=None, G=m.metric_from_energy(H, 0.01), H=H, S=S, shape=(N, 2),
                             dims=("particle", "velocity"), name="particles")
    v0 = rng.normal(size=(N, 2))
    assert s.dim == 2 * N and s.names is None
    flat = s.ravel(v0)
    np.testing.assert_array_equal(np.asarray(s.unravel(flat)), v0)
    # structured and flat inputs give the same field; an ensemble axis is kept
    np.testing.assert_array_equal(s.vector_field(v0), s.vector_field(flat))
    assert s.vector_field(np.stack([v0, v0])).shape == (2, 2 * N)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 7, 2\)"):
        s.check_state(np.zeros((N, 3)))
    traj = m.integrate(s, v0, 1.0, n_save=4)
    assert traj.field().shape == (5, N, 2)
    assert traj.energy_error().max() < 1e-12
    assert np.all(np.diff(traj.entropy) > 0)
    path = traj.save(tmp_path / "p.nc")
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds["state"].dims == ("time", "particle", "velocity")
    back = m.Trajectory.load(path)
    np.testing.assert_array_equal(back.field(), traj.field())
    with pytest.raises(ValueError, match="CSV"):
        traj.save(tmp_path / "p.csv")


def test_dict_state_harmonic_oscillators_match_the_closed_form(tmp_path):
    # fields q, p of N oscillators, canonical J applied field-wise: dq = p, dp = -omega^2 q
    N = 5
    omega = jnp.linspace(0.5, 1.5, N)

    def H(z, p):
        return 0.5 * jnp.sum(z["p"] ** 2 + (omega * z["q"]) ** 2)

    def J_mv(z, v, p):
        return {"q": v["p"], "p": -v["q"]}

    s = m.MetriplecticSystem(J=m.Operator(J_mv), G=None, H=H, S=lambda z, p: 0.0 * z["q"][0],
                             fields={"q": (N,), "p": (N,)},
                             dims={"q": ("oscillator",), "p": ("oscillator",)})
    q0 = np.linspace(1.0, 2.0, N)
    z0 = {"q": q0, "p": np.zeros(N)}
    t = 3.0
    traj = m.integrate(s, z0, t, n_save=3)
    np.testing.assert_allclose(traj.field("q")[-1], q0 * np.cos(np.asarray(omega) * t),
                               rtol=0, atol=1e-11)
    np.testing.assert_allclose(traj.field("p")[-1],
                               -q0 * np.asarray(omega) * np.sin(np.asarray(omega) * t),
                               rtol=0, atol=1e-11)
    back = m.Trajectory.load(traj.save(tmp_path / "d.nc"))
    np.testing.assert_array_equal(back.field("p"), traj.field("p"))
    with pytest.raises(ValueError, match=r"fields \['p', 'q'\]"):
        s.check_state({"q": q0})


def test_layout_errors_name_the_argument():
    H = lambda z, p: 0.0  # noqa: E731
    with pytest.raises(ValueError, match="exactly one of names"):
        m.MetriplecticSystem(J=None, G=None, H=H, S=H, names=("a",), shape=(2,))
    with pytest.raises(ValueError, match="dims: expected 2 axis name"):
        m.MetriplecticSystem(J=None, G=None, H=H, S=H, shape=(3, 2), dims=("x",))
    with pytest.raises(TypeError, match="J: expected a function"):
        m.MetriplecticSystem(J=3.0, G=None, H=H, S=H, names=("a",))
    with pytest.raises(ValueError, match="zeta: expected a finite number"):
        m.MetriplecticSystem(J=None, G=None, H=H, S=H, names=("a",), zeta="x")
    with pytest.raises(ValueError, match=r"params\['k'\]: expected a number"):
        m.MetriplecticSystem(J=None, G=None, H=H, S=H, names=("a",), params={"k": "abc"})


def test_shaped_state_accepts_flat_coordinates_and_checks_pass(rng):
    def H(v, p):
        return 0.5 * jnp.sum(v**2)

    s = m.MetriplecticSystem(J=None, G=m.metric_from_energy(H, 0.1), H=H,
                             S=lambda v, p: -jnp.sum(v**4), shape=(4, 2))
    v = rng.normal(size=(4, 2))
    np.testing.assert_array_equal(s.check_state(v.ravel()), s.check_state(v))
    for method in ("dense", "probe"):
        report = m.check_structure(s, around=v, method=method)
        assert report.passed, report.format_table()


# ------------------------------------------ the tensor builders and the operator type: closed forms

def _levi_civita():
    eps = np.zeros((3, 3, 3))
    for perm in itertools.permutations(range(3)):
        inversions = sum(perm[a] > perm[b] for a in range(3) for b in range(a + 1, 3))
        eps[perm] = (-1.0) ** inversions
    return eps


def test_canonical_poisson_is_the_symplectic_matrix_with_casimir_slots(rng):
    n_dof, n_extra = 2, 1
    Jt = m.canonical_poisson(n_dof, n_extra)
    z, v = rng.normal(size=5), rng.normal(size=5)
    want = np.zeros((5, 5))
    want[0, 2] = want[1, 3] = 1.0
    want[2, 0] = want[3, 1] = -1.0
    np.testing.assert_array_equal(Jt(z, {}), want)
    np.testing.assert_array_equal(Jt.mv(z, v, {}), want @ v)
    assert m.canonical_poisson(1)(np.zeros(2), {}).shape == (2, 2)
    for bad, msg in (((0,), "n_dof: expected a positive integer; got 0"),
                     ((1.5,), "n_dof: expected a positive integer; got 1.5"),
                     ((1, -1), "n_extra: expected a non-negative integer; got -1"),
                     ((1, 0.5), "n_extra: expected a non-negative integer; got 0.5")):
        with pytest.raises(ValueError, match=msg):
            m.canonical_poisson(*bad)
    assert m.canonical_poisson(1, 0)(np.zeros(2), {}).shape == (2, 2)


def test_structure_constants_are_the_lie_algebras():
    eps = _levi_civita()
    np.testing.assert_array_equal(m.so3_structure_constants(), eps)
    # se(3): [L_i, L_j] = eps_ijk L_k, [L_i, P_j] = eps_ijk P_k = [P_i, L_j], [P_i, P_j] = 0
    want = np.zeros((6, 6, 6))
    for i, j, k in itertools.product(range(3), repeat=3):
        want[i, j, k] = eps[i, j, k]
        want[i, 3 + j, 3 + k] = eps[i, j, k]
        want[3 + i, j, 3 + k] = eps[i, j, k]
    np.testing.assert_array_equal(m.se3_structure_constants(), want)


def test_lie_poisson_is_the_contraction_with_the_state(rng):
    c = m.se3_structure_constants()
    z, v = rng.normal(size=6), rng.normal(size=6)
    for sign in (-1.0, 1, 1.0):
        Jt = m.lie_poisson(c, sign=sign)
        want = sign * np.einsum("ijk,k->ij", c, z)
        np.testing.assert_allclose(Jt(z, {}), want, rtol=0, atol=4 * EPS)
        np.testing.assert_allclose(Jt.mv(z, v, {}), want @ v, rtol=0, atol=16 * EPS)
    # default sign -1: the rigid body's {L_i, L_j} = -eps_ijk L_k
    L = rng.normal(size=3)
    np.testing.assert_allclose(m.lie_poisson(m.so3_structure_constants())(L, {}),
                               -np.einsum("ijk,k->ij", _levi_civita(), L), atol=0)
    for bad, kw, msg in ((np.ones((3, 3)), {}, r"expected shape \(n, n, n\); got \(3, 3\)"),
                         (np.zeros((2, 3, 3)), {}, r"expected shape \(n, n, n\); got \(2, 3, 3\)"),
                         (np.zeros((3, 3, 2)), {}, r"expected shape \(n, n, n\); got \(3, 3, 2\)"),
                         (c, {"sign": 2.0}, "sign: expected \\+1 or -1; got 2.0"),
                         (c, {"sign": 0}, "sign: expected \\+1 or -1; got 0")):
        with pytest.raises(ValueError, match=msg):
            m.lie_poisson(bad, **kw)
    broken = c.copy()
    broken[0, 1, 2] += 1e-12
    with pytest.raises(ValueError, match="must be antisymmetric in the first two indices"):
        m.lie_poisson(broken)
    # symmetric in the last two but antisymmetric in the first two: accepted
    ok = np.zeros((3, 3, 3))
    ok[0, 1, 2], ok[1, 0, 2] = 1e-20, -1e-20
    m.lie_poisson(ok)
    # round-off below the scale-relative tolerance is accepted
    big = 1e6 * m.so3_structure_constants()
    big[0, 1, 2] += 1e-9
    m.lie_poisson(big)


def test_metric_from_energy_every_form_of_k(rng):
    inertia = np.array([3.0, 2.0, 0.5])

    def H(z, p):
        return 0.5 * jnp.sum(z**2 / inertia)

    z, v = rng.normal(size=3), rng.normal(size=3)
    g = z / inertia
    base = (g @ g) * np.eye(3) - np.outer(g, g)
    params = {"kk": jnp.asarray(0.3)}
    for k, scale in ((0.7, 0.7), (2, 2.0), ("kk", 0.3), (lambda z, p: p["kk"] * 2.0, 0.6)):
        G = m.metric_from_energy(H, k)
        np.testing.assert_allclose(G(z, params), scale * base, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(G.mv(z, v, params), scale * base @ v, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(G.mv(z, g, params), np.zeros(3), atol=8 * EPS)
    np.testing.assert_allclose(m.metric_from_energy(H)(z, {}), base, rtol=1e-14, atol=1e-15)

    # a dict state: the product works field by field, |g|^2 v - g (g . v) over all fields
    def Hd(z, p):
        return 0.5 * jnp.sum(z["a"] ** 2) + jnp.sum(z["b"] ** 3) / 3

    zd = {"a": rng.normal(size=2), "b": rng.normal(size=(2, 2))}
    vd = {"a": rng.normal(size=2), "b": rng.normal(size=(2, 2))}
    gd = np.r_[zd["a"], (zd["b"] ** 2).ravel()]
    vf = np.r_[vd["a"], vd["b"].ravel()]
    want = (gd @ gd) * vf - gd * (gd @ vf)
    out = m.metric_from_energy(Hd, 1.5).mv(zd, vd, {})
    got = np.r_[out["a"], np.asarray(out["b"]).ravel()]
    np.testing.assert_allclose(got, 1.5 * want, rtol=1e-13, atol=1e-15)
    Gd = m.metric_from_energy(Hd, 1.5)(zd, {})
    np.testing.assert_allclose(Gd, 1.5 * ((gd @ gd) * np.eye(6) - np.outer(gd, gd)), rtol=1e-13,
                               atol=1e-15)
    np.testing.assert_allclose(_tree_dot(zd, vd), zd["a"] @ vd["a"] + np.sum(zd["b"] * vd["b"]),
                               rtol=1e-14)
    np.testing.assert_allclose(_tree_dot(zd["a"], vd["a"]), zd["a"] @ vd["a"], rtol=1e-14)


def _dense_only(matrix):
    return lambda z, p: jnp.asarray(matrix) * (1.0 + 0.0 * z[0])


def test_direct_sum_is_block_diagonal_for_runs_and_mixed_blocks(rng):
    rot = m.lie_poisson(m.so3_structure_constants())
    can = m.canonical_poisson(1)
    const = _dense_only([[0.0, 2.0], [-2.0, 0.0]])
    blocks = [(rot, 3), (rot, 3), (can, 2), (const, 2), (rot, 3), (const, 2), (const, 2)]
    D = m.direct_sum(blocks)
    n = sum(size for _, size in blocks)
    z, v = rng.normal(size=n), rng.normal(size=n)
    mats, a = [], 0
    for fn, size in blocks:
        mats.append(np.asarray(fn(z[a:a + size], {})))
        a += size
    from scipy.linalg import block_diag

    want = block_diag(*mats)
    np.testing.assert_allclose(D(z, {}), want, rtol=0, atol=0)
    np.testing.assert_allclose(D.mv(z, v, {}), want @ v, rtol=1e-14, atol=1e-15)
    with pytest.raises(ValueError, match=f"state: expected dimension {n}; got {n - 1}"):
        D.mv(z[:-1], v[:-1], {})
    with pytest.raises(ValueError, match=f"state: expected dimension {n}; got {n + 1}"):
        D(np.r_[z, 0.0], {})
    # a block with no dense form makes the sum matrix-free
    free = m.Operator(lambda z, v, p: 3.0 * v)
    Df = m.direct_sum([(free, 2), (can, 2)])
    assert not Df.has_dense and Df.matrix_free
    np.testing.assert_allclose(Df.mv(z[:4], v[:4], {}), np.r_[3 * v[:2], v[3], -v[2]], atol=0)
    assert m.direct_sum([(const, 2)]).has_dense
    for bad, msg in (([], r"^blocks: expected at least one \(tensor, size\) pair$"),
                     ([(rot, 0)], "blocks: each entry must be"),
                     ([(rot, 1.5)], "blocks: each entry must be"),
                     ([(rot, 3), (np.eye(2), 2)], "blocks: each entry must be")):
        with pytest.raises(ValueError, match=msg):
            m.direct_sum(bad)
    # the same object with a different size is a new run, not a repeat
    D2 = m.direct_sum([(m.canonical_poisson(1), 2), (can, 2), (can, 2)])
    np.testing.assert_array_equal(D2(np.zeros(6), {}), block_diag(*[np.asarray(can(0, 0))] * 3))
    same = _dense_only(np.eye(1))
    np.testing.assert_array_equal(m.direct_sum([(same, 1), (same, 1)])(np.zeros(2), {}),
                                  np.eye(2))


def test_operator_type_and_its_conversions():
    def dense(z, p):
        return jnp.eye(2)

    def mv(z, v, p):
        return v

    both = m.Operator(mv, dense, name="both")
    assert both.has_dense and both.matrix_free and both.name == "both"
    assert both.mv is mv and both.dense_fn is dense
    np.testing.assert_array_equal(both(np.zeros(2), {}), np.eye(2))
    free = m.Operator(mv)
    assert not free.has_dense and free.matrix_free and free.name == "operator"
    with pytest.raises(ValueError, match="operator: this operator is matrix-free"):
        free(np.zeros(2), {})
    only = m.Operator(dense=dense)
    assert only.has_dense and not only.matrix_free
    with pytest.raises(ValueError, match=r"Operator: give mv\(z, v, params\), dense"):
        m.Operator()
    with pytest.raises(TypeError, match=r"mv: expected a function \(z, v, params\)"):
        m.Operator(3.0)
    with pytest.raises(TypeError, match=r"dense: expected a function \(z, params\) -> \(n, n\)"):
        m.Operator(mv, dense=3.0)
    assert m.Operator.from_matrix(both) is both
    fm = m.Operator.from_matrix(dense, name="Q")
    assert fm.name == "Q" and fm.mv is None and fm.dense_fn is dense
    assert m.Operator.from_matrix(dense).name == "operator"
    with pytest.raises(TypeError, match=r"Q: expected a function \(z, params\) -> \(n, n\)"):
        m.Operator.from_matrix(3.0, name="Q")
    assert as_operator(None, "J") is None
    assert as_operator(both, "J") is both
    conv = as_operator(dense, "G")
    assert conv.name == "G" and conv.dense_fn is dense and conv.mv is None
    with pytest.raises(TypeError, match=r"G: expected a function \(z, params\) -> \(n, n\), a "
                                        r"metriplectic.Operator or None; got 3.0"):
        as_operator(3.0, "G")


def test_operator_messages_and_repr_are_complete():
    free = m.Operator(lambda z, v, p: v, name="Jfree")
    with pytest.raises(ValueError, match=r"^Jfree: this operator is matrix-free \(no dense form "
                                         r"was given\); use its products, or give "
                                         r"Operator\(mv, dense=\.\.\.\) for a small system$"):
        free(np.zeros(2), {})
    dense = m.Operator.from_matrix(lambda z, p: jnp.eye(2), name="G")
    both = m.Operator(lambda z, v, p: v, lambda z, p: jnp.eye(2), name="both")
    assert repr(free) == "Operator('Jfree', mv)"
    assert repr(dense) == "Operator('G', dense)"
    assert repr(both) == "Operator('both', mv+dense)"
    with pytest.raises(ValueError, match=r"^Operator: give mv\(z, v, params\), dense\(z, params\), "
                                         r"or both$"):
        m.Operator()


def test_constant_tensor_and_parameter_dependent_blocks(rng):
    C = m.constant_tensor([[0, 2], [-2, 0]])
    assert C.name == "constant"
    z, v = rng.normal(size=2), rng.normal(size=2)
    assert C(z, {}).dtype == jnp.float64
    np.testing.assert_array_equal(C(z, {}), [[0.0, 2.0], [-2.0, 0.0]])
    np.testing.assert_array_equal(C.mv(z, v, {}), [2 * v[1], -2 * v[0]])
    for bad in (np.zeros((2, 3)), np.zeros(3), np.zeros((2, 2, 2))):
        with pytest.raises(ValueError, match=r"^matrix: expected a square 2-D array; got shape "):
            m.constant_tensor(bad)
    # a dense-only block whose matrix depends on the parameters: the direct sum's product
    # passes them on (J = w [[0, 1], [-1, 0]] on each of two oscillators)
    blk = lambda z, p: p["w"] * jnp.array([[0.0, 1.0], [-1.0, 0.0]])  # noqa: E731
    D = m.direct_sum([(blk, 2), (blk, 2)])
    z4, v4 = rng.normal(size=4), rng.normal(size=4)
    np.testing.assert_allclose(D.mv(z4, v4, {"w": 3.0}),
                               3.0 * np.array([v4[1], -v4[0], v4[3], -v4[2]]), rtol=1e-15)
