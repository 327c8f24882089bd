"""Ensembles and sweeps: the structure-of-arrays DOP853 loop against SciPy lane by lane, the
sweep's physics (final axis and |L| from energy conservation), its files, resuming, and a Dask
cluster giving the in-process result bit for bit."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import metriplectic as mp
from metriplectic import sweep as sw
from metriplectic._ensemble import dop853_tableau, solve_ensemble, system_field
from metriplectic._soa import Unsupported, soa_field
from metriplectic.cli import main
from metriplectic.zoo import examples
from metriplectic.zoo.rigid_body import rigid_body

INERTIA = np.array([10.0, 5.0, 1.0])
CHUNK = 4  # one compiled chunk program shared by the sweep tests


def servo(t, L, gain=0.1):
    w = L / INERTIA
    return np.cross(L, w) + gain * ((w @ w) * L - (L @ w) * w)


STARTS = np.array([[0.3, -1.2, 0.5], [1.0, 0.1, 0.1], [-0.2, 0.4, 1.5], [0.9, 0.9, -0.3],
                   [0.05, 1.0, 0.02]])


def test_ensemble_takes_scipys_steps_lane_by_lane():
    out = mp.integrate_ensemble(rigid_body(INERTIA, 0.1), STARTS, 20.0, rtol=1e-10)
    for i, L0 in enumerate(STARTS):
        ref = solve_ivp(servo, (0, 20.0), L0, method="DOP853", rtol=1e-10, atol=1e-12)
        assert out["evaluations"][i] == ref.nfev  # same steps, same rejections
        np.testing.assert_allclose(out["z_final"][i], ref.y[:, -1], rtol=0, atol=1e-12)


def test_threads_split_the_starts_without_changing_their_steps():
    """Chunks of starts run from several threads (one compiled program): each start takes the
    steps it takes alone and ends at the same state to round-off; bad counts are refused."""
    system = rigid_body(INERTIA, 0.1)
    starts = np.random.default_rng(4).normal(size=(7, 3))
    # one end time per start, out of order: the starts are run ordered by end time, and each
    # result must come back to its own start
    t_end = np.linspace(5.0, 20.0, 7)[[3, 0, 6, 1, 5, 2, 4]]
    one = mp.integrate_ensemble(system, starts, t_end, threads=1)
    three = mp.integrate_ensemble(system, starts, t_end, threads=3)  # 3 + 3 + 1 padded to 3
    np.testing.assert_array_equal(one["t_final"], t_end)
    for i in (1, 2):
        ref = solve_ivp(servo, (0, t_end[i]), starts[i], method="DOP853", rtol=1e-10,
                        atol=1e-12)
        assert one["evaluations"][i] == ref.nfev
        np.testing.assert_allclose(one["z_final"][i], ref.y[:, -1], rtol=0, atol=1e-12)
    for k in ("steps", "rejected", "evaluations", "status", "t_final"):
        np.testing.assert_array_equal(three[k], one[k])
    np.testing.assert_allclose(three["z_final"], one["z_final"], rtol=0, atol=1e-12)
    # the control: chunks that lost their order would not pass
    assert not np.array_equal(one["t_final"], one["t_final"][::-1])
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads: expected a positive integer"):
            mp.integrate_ensemble(system, starts, 1.0, threads=bad)


def test_refilled_slots_give_each_start_the_same_steps():
    system = rigid_body(INERTIA, 0.1)
    grid = jnp.full((len(STARTS), 1), 20.0)

    def run(slots):
        return jax.jit(lambda Z: solve_ensemble(system_field(system), Z, grid, rtol=1e-10,
                                                atol=1e-12, slots=slots))(jnp.asarray(STARTS.T))

    full, two = run(None), run(2)
    np.testing.assert_array_equal(np.asarray(full["steps"]), np.asarray(two["steps"]))
    np.testing.assert_allclose(np.asarray(two["z_final"]), np.asarray(full["z_final"]),
                               rtol=0, atol=1e-13)


def test_lockstep_lanes_and_the_queue_agree_on_steps_stops_and_records():
    """A slot per start (lockstep, no queue: an ended lane is frozen) against two refilled
    slots: the same steps, stops, saved states and per-lane records for every start."""
    system = rigid_body(INERTIA, 0.1)
    starts = np.random.default_rng(5).normal(size=(9, 3))

    def stop(Z):
        return jnp.abs(Z[2]) > 1.0

    def monitor_init(Z):
        return {"attempts": jnp.zeros(Z.shape[1], jnp.int32), "peak": jnp.abs(Z[0])}

    def monitor(m, t_old, z_old, t_new, z_new, accepted):
        return {"attempts": m["attempts"] + 1, "peak": jnp.maximum(m["peak"], jnp.abs(z_new[0]))}

    def run(slots, times):
        grid = jnp.asarray(np.broadcast_to(times, (len(starts), len(times))))
        out = jax.jit(lambda Z: solve_ensemble(
            system_field(system), Z, grid, rtol=1e-10, atol=1e-12, stop=stop, monitor=monitor,
            monitor_init=monitor_init, slots=slots))(jnp.asarray(starts.T))
        return jax.tree_util.tree_map(np.asarray, out)

    for times in ([20.0], [2.0, 7.0, 20.0]):
        lock, queue = run(None, times), run(2, times)
        assert set(lock["status"]) == {0, 1}  # both endings are exercised
        for k in ("steps", "rejected", "status", "t_final"):
            np.testing.assert_array_equal(lock[k], queue[k])
        np.testing.assert_array_equal(lock["monitor"]["attempts"], queue["monitor"]["attempts"])
        # Round-off only: XLA rounds a batch of 9 lanes and one of 2 differently, and a lane
        # passing near the free body's unstable axis amplifies it (up to 4e-8 here)
        np.testing.assert_allclose(lock["monitor"]["peak"], queue["monitor"]["peak"], rtol=1e-6)
        np.testing.assert_allclose(lock["z_final"], queue["z_final"], rtol=0, atol=1e-6)
        np.testing.assert_allclose(lock["zs"], queue["zs"], rtol=0, atol=1e-6)  # NaN alike
        # a state is saved exactly where its start reached that time
        reached = lock["t_final"][:, None] >= np.asarray(times)[None, :]
        np.testing.assert_array_equal(np.isfinite(lock["zs"][..., 0]), reached)
        np.testing.assert_allclose(lock["zs"][:, -1][reached[:, -1]],
                                   lock["z_final"].T[reached[:, -1]], rtol=0, atol=0)


def test_a_wrong_tableau_is_caught():
    # negative control for the comparison above: one perturbed weight, and SciPy disagrees
    tab = dop853_tableau()
    tab["B"] = tab["B"].copy()
    tab["B"][5] += 1e-3
    tab["B"][0] -= 1e-3  # keeps consistency (sum b = 1): order drops, the test must notice
    system = rigid_body(INERTIA, 0.1)
    out = jax.jit(lambda Z: solve_ensemble(system_field(system), Z,
                                           jnp.full((len(STARTS), 1), 20.0), rtol=1e-10,
                                           atol=1e-12, tableau=tab))(jnp.asarray(STARTS.T))
    ref = solve_ivp(servo, (0, 20.0), STARTS[0], method="DOP853", rtol=1e-10, atol=1e-12)
    assert np.abs(np.asarray(out["z_final"])[:, 0] - ref.y[:, -1]).max() > 1e-8


@pytest.mark.parametrize("name", sorted(examples()))
def test_component_expansion_equals_vmap(name):
    system, z0 = examples()[name].build()
    rng = np.random.default_rng(1)
    Z = jnp.asarray(np.asarray(z0)[:, None] * (1 + 0.05 * rng.normal(size=(len(z0), 6))))
    fast = jax.jit(system_field(system))(Z)
    plain = jax.jit(system_field(system, expand=False))(Z)
    np.testing.assert_allclose(np.asarray(fast), np.asarray(plain), rtol=1e-13,
                               atol=1e-13 * float(jnp.abs(plain).max()))


def test_expansion_refuses_what_it_cannot_do():
    with pytest.raises(Unsupported):
        soa_field(lambda z: jnp.sort(z), 3)


def test_separatrices_lie_on_the_middle_energy():
    for inertia in ((10.0, 5.0, 1.0), (2.0, 7.0, 3.0)):
        I = np.asarray(inertia)
        curves = sw.separatrices(inertia)
        assert len(curves) == 2
        for c in curves:
            np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0, atol=1e-14)
            np.testing.assert_allclose(np.sum(c * c / I, axis=1), 1 / np.median(I), atol=1e-14)
        # negative control: the level of another axis is not met
        assert np.abs(np.sum(curves[0] ** 2 / I, axis=1) - 1 / I.max()).max() > 1e-2


def test_sphere_points_are_unit_and_spread():
    pts = sw.fibonacci_sphere(400)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-14)
    assert np.abs(pts.mean(axis=0)).max() < 0.01  # no preferred direction
    grid = sw.latlon_grid(5)
    assert grid.shape == (25, 3)
    np.testing.assert_allclose(np.linalg.norm(grid, axis=1), 1.0, atol=1e-14)


@pytest.mark.parametrize("gain, axis", [(0.1, 1), (-0.1, 3)])
def test_sweep_relaxes_to_the_axis_energy_conservation_predicts(gain, axis):
    L0 = sw.fibonacci_sphere(6)
    res = sw.sweep(INERTIA, gain, L0, chunk=CHUNK)
    assert np.all(res["axis"] == axis)
    H0 = 0.5 * np.sum(L0**2 / INERTIA, axis=1)
    np.testing.assert_allclose(res["L_final_norm"], np.sqrt(2 * INERTIA[axis - 1] * H0),
                               rtol=1e-9)
    assert np.all(res["time_to_1deg"] < res["time_to_angle_tol"])
    assert np.all(res["time_to_angle_tol"] <= res["t_final"])
    assert np.all(res["energy_rel_error_max"] < 1e-8)
    # negative control: stopped long before alignment, nothing is reported aligned
    short = sw.sweep(INERTIA, gain, L0, chunk=CHUNK, t_max=5.0)
    assert np.all(short["axis"] == 0) and np.all(np.isnan(short["time_to_angle_tol"]))


def test_cli_writes_netcdf_json_and_map(tmp_path, capsys):
    import xarray as xr

    out = tmp_path / "s.nc"
    argv = ["sweep", "rigid-body", "--inertia", "10", "5", "1", "--gain", "0.1", "--starts",
            "6", "--chunk", str(CHUNK), "--out", str(out), "--plot", str(tmp_path), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["starts"] == 6
    assert summary["fraction_per_axis"] == {"1": 1.0, "2": 0.0, "3": 0.0}
    assert set(summary["time_to_1deg"]) == {"min", "median", "max"}
    assert summary["time_to_1deg"]["min"] <= summary["time_to_1deg"]["median"]
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds["axis"].dims == ("start",) and ds.sizes["start"] == 6
        assert ds["L0"].dims == ("start", "component")
        for var in ("L_final_norm", "time_to_1deg", "time_to_angle_tol",
                    "energy_rel_error_max"):
            assert ds[var].dims == ("start",)
    assert (tmp_path / "sweep_map.png").stat().st_size > 10_000
    assert not (tmp_path / "s.nc.chunks").exists()  # cleaned up after a complete sweep


def test_interrupted_sweep_resumes_from_its_chunks(tmp_path, monkeypatch):
    L0 = sw.fibonacci_sphere(10)  # 3 chunks of 4 (the last padded)
    whole = sw.sweep(INERTIA, 0.1, L0, chunk=CHUNK)
    out = tmp_path / "r.nc"

    def stop_after_two(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.sweep(INERTIA, 0.1, L0, chunk=CHUNK, out=out, progress=stop_after_two)
    assert not out.exists() and len(list((tmp_path / "r.nc.chunks").iterdir())) == 2
    calls = []
    real = sw.run_chunk
    monkeypatch.setattr(sw, "run_chunk", lambda spec: calls.append(1) or real(spec))
    resumed = sw.sweep(INERTIA, 0.1, L0, chunk=CHUNK, out=out)
    assert calls == [1]  # only the missing chunk was computed
    for key in sw.FIELDS:
        np.testing.assert_array_equal(resumed[key], whole[key])
    # chunks of another sweep (different gain) are never reused
    other = sw.sweep(INERTIA, -0.1, L0, chunk=CHUNK, out=tmp_path / "o.nc")
    assert np.all(other["axis"] == 3)


def test_dask_cluster_gives_the_in_process_result_bit_for_bit():
    distributed = pytest.importorskip("distributed")
    L0 = sw.fibonacci_sphere(10)
    here = sw.sweep(INERTIA, 0.1, L0, chunk=CHUNK)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        there = sw.sweep(INERTIA, 0.1, L0, chunk=CHUNK, scheduler=client)
        assert len(client.scheduler_info()["workers"]) == 2
    for key in ("L0", *sw.FIELDS):
        np.testing.assert_array_equal(there[key], here[key])
