"""Brackets as operators and shaped states: one core for a 3-component body and a large system."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import EPS, largest_intermediate

import metriplectic as m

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
