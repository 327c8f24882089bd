"""The tensor builders and the operator type against their closed forms (mutants of
metriplectic.brackets and metriplectic.operators)."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS

import metriplectic as m
from metriplectic.brackets import _tree_dot
from metriplectic.operators import as_operator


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
