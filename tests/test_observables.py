"""Observables instead of states, one solver path for every method, events for the scheme."""

from __future__ import annotations

import numpy as np
import pytest

import metriplectic as mp
from metriplectic import _cache
from metriplectic.zoo import conduction, get_example

#: Large enough that the saved states (N_SAVE + 1, N) dwarf everything else a run keeps.
N = 5_000
N_SAVE = 20
DT = 0.1
T_END = 2.0


def _observables() -> dict:
    import jax.numpy as jnp

    def mean_T(z):
        return jnp.mean(jnp.exp(z))  # c = 1: T_i = exp(S_i)

    def var_T(z):
        T = jnp.exp(z)
        return jnp.mean((T - jnp.mean(T)) ** 2)

    def edge_T(z):
        return jnp.exp(z[:4])  # an array-valued observable: its own axis in NetCDF

    return {"mean_T": mean_T, "var_T": var_T, "edge_T": edge_T}


def _reference(zs: np.ndarray) -> dict[str, np.ndarray]:
    """The same functions of saved states, computed independently with NumPy."""
    T = np.exp(zs)
    return {"mean_T": T.mean(axis=-1), "var_T": T.var(axis=-1), "edge_T": T[..., :4]}


def _bytes(program) -> int:
    mem = program.memory_analysis()
    return mem.output_size_in_bytes + mem.temp_size_in_bytes


def _run_and_program(*args, **kwargs):
    """The trajectory and the largest compiled program the call added to the cache."""
    mark = len(_cache._memory)
    traj = mp.integrate(*args, **kwargs)
    new = list(_cache._memory.values())[mark:]
    return traj, (max(new, key=_bytes) if new else None)


@pytest.fixture(scope="module")
def chain_runs():
    system, z0 = get_example("conduction-chain").build(N=N)
    assert system.dim == N
    kw = {"method": "discrete-gradient", "dt": DT}
    with_states, full_prog = _run_and_program(system, z0, T_END, n_save=N_SAVE, **kw)
    light, light_prog = _run_and_program(system, z0, T_END, n_save=N_SAVE, save_states=False,
                                         observables=_observables(), **kw)
    _, full_few = _run_and_program(system, z0, T_END, n_save=2, **kw)
    _, light_few = _run_and_program(system, z0, T_END, n_save=2, save_states=False,
                                    observables=_observables(), **kw)
    programs = {"full": full_prog, "light": light_prog, "full_few": full_few,
                "light_few": light_few}
    return system, z0, with_states, light, programs


def test_observables_equal_the_functions_of_saved_states(chain_runs) -> None:
    system, _, full, light, _ = chain_runs
    assert light.z is None and full.z.shape == (N_SAVE + 1, N)
    ref = _reference(full.z)
    for name, value in ref.items():
        got = light.observables[name]
        assert got.shape == value.shape, name
        scale = np.abs(value).max()
        np.testing.assert_allclose(got, value, rtol=0, atol=64 * np.finfo(float).eps * scale)
    # the energy and entropy series are those of the states (H = sum T_i, S = sum S_i)
    np.testing.assert_allclose(light.energy, np.exp(full.z).sum(axis=-1), rtol=1e-14)
    np.testing.assert_allclose(light.entropy, full.z.sum(axis=-1), rtol=1e-14, atol=1e-10)
    # physics through the observables alone: the mean temperature is the conserved energy / N,
    # the variance decays (heat spreads) and matches the exact cosine-mode solution
    np.testing.assert_allclose(light.observables["mean_T"], light.energy / N, rtol=1e-14)
    assert np.all(np.diff(light.observables["var_T"]) < 0)
    exact = conduction.temperatures(system, conduction.chain_exact(system, full.z[0], light.t))
    np.testing.assert_allclose(light.observables["var_T"], exact.var(axis=-1), rtol=1e-3)


def test_negative_control_rows_one_save_apart_disagree(chain_runs) -> None:
    """An observable series off by one saved row (a saving bug) fails the comparison above."""
    _, _, full, light, _ = chain_runs
    shifted = _reference(full.z[1:])["var_T"]
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(light.observables["var_T"][:-1], shifted, rtol=0,
                                   atol=64 * np.finfo(float).eps)


def test_run_without_states_allocates_no_state_rows(chain_runs) -> None:
    """The memory of the compiled light solve does not grow with the saved rows (it returns
    one state, its end).

    From ``n_save = 2`` to ``N_SAVE`` the light run's outputs and temporaries grow by far less
    than one state per extra row (its per-row series are scalars and a 4-vector), while the run
    that keeps states grows by at least ``(N_SAVE - 2) * N`` floats (the control), and returns
    its ``(N_SAVE + 1, N)`` rows.
    """
    _, _, _, _, programs = chain_runs
    assert all(programs.values()), "each run compiles a program of its own"
    extra_rows = (N_SAVE - 2) * N * 8
    light_growth = _bytes(programs["light"]) - _bytes(programs["light_few"])
    full_growth = _bytes(programs["full"]) - _bytes(programs["full_few"])
    assert light_growth < 0.01 * extra_rows, light_growth
    assert full_growth >= extra_rows, full_growth
    # the light run hands back one state, its end (a next segment starts there), not its rows
    assert programs["light"].memory_analysis().output_size_in_bytes < 2 * N * 8
    assert programs["full"].memory_analysis().output_size_in_bytes >= (N_SAVE + 1) * N * 8


def test_observables_round_trip_through_netcdf(chain_runs, tmp_path) -> None:
    import xarray as xr

    _, _, with_states, light, _ = chain_runs
    path = light.save(tmp_path / "light.nc")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds["var_T"].dims == ("time",)
        assert ds["edge_T"].dims == ("time", "edge_T_dim0")
        assert "state" not in ds
    back = mp.Trajectory.load(path)
    assert back.z is None and sorted(back.observables) == ["edge_T", "mean_T", "var_T"]
    for name, value in light.observables.items():
        np.testing.assert_array_equal(back.observables[name], value)
    np.testing.assert_array_equal(back.energy, light.energy)
    with pytest.raises(ValueError, match="^z: this run kept no states"):
        back.component("S1")
    with xr.open_dataset(path, engine="h5netcdf") as ds:  # the end state alone, by component
        assert ds["final_state"].dims == ("component",)
    np.testing.assert_array_equal(back.z_final, light.z_final)
    # the scheme's end state (to round-off: the two programs differ in what they save), and
    # not the row before (the control)
    np.testing.assert_allclose(light.z_final, with_states.z[-1], rtol=0,
                               atol=8 * np.finfo(float).eps * np.max(np.abs(with_states.z)))
    assert np.max(np.abs(light.z_final - with_states.z[-2])) > 1e3 * np.max(
        np.abs(light.z_final - with_states.z[-1]))


def test_observables_of_a_batch_and_of_a_diffrax_method() -> None:
    system, z0 = get_example("conduction-chain").build(N=12)
    batch = np.stack([z0, z0[::-1], 0.5 * z0])
    obs = {"S_total": lambda z: z.sum()}
    for method, kw in (("dopri8", {}), ("discrete-gradient", {"dt": 0.05})):
        light = mp.integrate(system, batch, 1.0, method=method, n_save=5, observables=obs,
                             save_states=False, **kw)
        full = mp.integrate(system, batch, 1.0, method=method, n_save=5, **kw)
        assert light.observables["S_total"].shape == (3, 6) and light.batched
        np.testing.assert_allclose(light.observables["S_total"], full.z.sum(axis=-1),
                                   rtol=0, atol=1e-13)
        np.testing.assert_array_equal(light.entropy, full.entropy)


def test_the_scheme_evaluates_observables_once_per_row_asked_for() -> None:
    """The save grid is padded to a bucket of rows (one program for nearby n_save) with copies
    of t_end; the scheme evaluates its observables on the rows asked for only (the last one,
    at t_end, once), not on the padding: n_save = 4 is 5 rows in a bucket of 8, 5 evaluations
    where evaluating every padded row and t1 makes 9."""
    import jax
    import jax.numpy as jnp

    system, z0 = get_example("conduction-chain").build(N=6)
    calls = []

    def S_total(z):
        jax.debug.callback(lambda: calls.append(1))
        return jnp.sum(z)

    _cache.set_enabled(False)  # a host callback: compile in memory, keep no file
    try:
        light = mp.integrate(system, z0, 1.0, method="discrete-gradient", dt=0.05, n_save=4,
                             observables={"S_total": S_total}, save_states=False)
    finally:
        _cache.set_enabled(None)
    assert len(calls) == 5
    # the rows are those of the states: S = sum_i S_i row by row, the last (t_end) one included,
    # which a padded row's placeholder (zeros inside the program) would not be
    assert abs(light.entropy[-1]) > 1e-3
    np.testing.assert_allclose(light.observables["S_total"], light.entropy, rtol=0,
                               atol=1e-13)


def test_bad_observables_are_one_line_errors() -> None:
    system, z0 = get_example("conduction-chain").build(N=4)
    kw = {"method": "discrete-gradient", "dt": 0.1}
    cases = [
        ({"energy": lambda z: z.sum()}, r"^observables: names must be identifiers other than"),
        ({"bad name": lambda z: z.sum()}, r"^observables: names must be identifiers"),
        ({"x": 3}, r"^observables: 'x' must be a function"),
        ({"x": lambda z: z["missing"]}, r"^observables: 'x' cannot be traced"),
        ([lambda z: z], r"^observables: expected a dict"),
    ]
    for obs, pattern in cases:
        with pytest.raises(ValueError, match=pattern) as info:
            mp.integrate(system, z0, 1.0, observables=obs, **kw)
        assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="^save_states: expected True or False"):
        mp.integrate(system, z0, 1.0, save_states="no", **kw)


# ----------------------------------------------------------------------------- one solver path
def test_events_stop_the_discrete_gradient_scheme() -> None:
    """The scheme now takes events like the diffrax methods: it stops at the end of the first
    step where the event holds, on the scheme's own step grid, and conserves H up to there."""
    system, z0 = get_example("conduction-chain").build(N=10)

    def spread_below(t, z, s):
        import jax.numpy as jnp

        T = jnp.exp(z)
        return jnp.max(T) - jnp.min(T) < 0.5

    full = mp.integrate(system, z0, 20.0, method="discrete-gradient", dt=0.1, n_save=200)
    T = np.exp(full.z)
    first = int(np.argmax(T.max(axis=1) - T.min(axis=1) < 0.5))  # every step is saved here
    stopped = mp.integrate(system, z0, 20.0, method="discrete-gradient", dt=0.1, n_save=200,
                           event=spread_below)
    assert 0 < first < 200
    assert stopped.stats["t_final"] == pytest.approx(0.1 * first, abs=1e-12)
    assert stopped.t[-1] == pytest.approx(0.1 * first, abs=1e-12)
    np.testing.assert_array_equal(stopped.z, full.z[: first + 1])
    assert stopped.energy_error().max() <= 16 * np.finfo(float).eps  # H's own round-off
    # negative control: an event that never holds runs to t_end
    never = mp.integrate(system, z0, 20.0, method="discrete-gradient", dt=0.1, n_save=200,
                         event=lambda t, z, s: t < -1.0)
    np.testing.assert_array_equal(never.z, full.z)


def test_diffrax_solver_objects_are_methods() -> None:
    import diffrax

    system, z0 = get_example("conduction-chain").build(N=6)
    by_name = mp.integrate(system, z0, 1.0, method="tsit5", n_save=4)
    by_object = mp.integrate(system, z0, 1.0, method=diffrax.Tsit5(), n_save=4)
    np.testing.assert_array_equal(by_object.z, by_name.z)
    assert by_object.method == "tsit5"
    fixed = mp.integrate(system, z0, 1.0, method=diffrax.Heun(), adaptive=False, dt=0.01,
                         n_save=4)
    assert fixed.stats["steps"] == 100
    np.testing.assert_allclose(fixed.z[-1], by_name.z[-1], rtol=0, atol=1e-4)
    with pytest.raises(TypeError, match="^method: expected a method name"):
        mp.integrate(system, z0, 1.0, method=object())


def test_the_scheme_compiles_its_save_function_once() -> None:
    """The scheme saves its rows itself, from one call site in its step: the compiled program
    holds one copy of the observables. diffrax's own saving (a Runge-Kutta method, the
    negative control) compiles the save function more than once: in its per-step save loop,
    in the branch it takes when t0 = t1 and at t1. Counted by an operation only the observable
    uses (atan2) in the lowered programs."""
    import jax.numpy as jnp

    system, z0 = get_example("conduction-chain").build(N=7)
    obs = {"angle": lambda z: jnp.arctan2(z[0], z[1])}
    _cache.set_enabled(False)
    try:
        counts = {}
        for method, extra in (("discrete-gradient", {"dt": 0.1}), ("dopri5", {})):
            mark = len(_cache._memory)
            traj = mp.integrate(system, z0, 1.0, method=method, n_save=5, observables=obs,
                                save_states=False, **extra)
            # the cache holds a program under two keys (its digest and this process's key)
            programs = {id(p): p for p in list(_cache._memory.values())[mark:]}.values()
            counts[method] = sum(p.as_text().count("atan2(") for p in programs)
            np.testing.assert_allclose(traj.observables["angle"][0],
                                       np.arctan2(z0[0], z0[1]), rtol=1e-15)
    finally:
        _cache.set_enabled(None)
    assert counts["discrete-gradient"] == 1, counts
    assert counts["dopri5"] >= 2, counts
