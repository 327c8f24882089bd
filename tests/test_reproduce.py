"""`metriplectic reproduce`: the files it promises, its summary keys, resuming, and its event
times located inside the steps (against SciPy's located events)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from metriplectic.cli import main
from metriplectic.reproduce import ANGLE_TOL, PAPER_AXIS, PAPER_RUNS, first_crossing, run_cases
from metriplectic.zoo.rigid_body import axis_angle

SUMMARY_KEYS = {"gain", "L0", "t_end", "L_final", "axis", "L_final_predicted", "time_to_1deg",
                "energy_rel_error_max", "entropy_monotone", "power_max"}


def test_reproduce_writes_figures_summary_and_report_and_resumes(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out), "--n-save", "400"]) == 0
    for k in range(1, 13):
        for suffix in ("png", "svg"):
            assert (out / f"figure{k:02d}.{suffix}").stat().st_size > 1000
    assert (out / "cycle_convergence.png").exists() and (out / "cycle_convergence.svg").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["inertia"] == [10.0, 5.0, 1.0]
    assert len(summary["runs"]) == 6
    for run in summary["runs"]:
        assert SUMMARY_KEYS <= set(run)
        assert run["axis"] == PAPER_AXIS[run["gain"]]
        np.testing.assert_allclose(np.abs(run["L_final"]), np.abs(run["L_final_predicted"]),
                                   atol=5e-6)
        assert run["entropy_monotone"] and run["power_max"] < 1e-15
        assert run["time_to_1deg"] < run["time_to_angle_tol"] <= run["t_end"]
    report = (out / "report.md").read_text()
    assert report.count("(agrees)") == 6 and "Figures 11 and 12" in report
    # resume: the saved runs are reused and give the same summary
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    assert len(stamps) == 6
    assert main(["reproduce", "--out", str(out), "--n-save", "400", "--no-cycle"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == stamps
    again = json.loads((out / "summary.json").read_text())
    assert [r["L_final"] for r in again["runs"]] == [r["L_final"] for r in summary["runs"]]


# ------------------------------------------------------------- event times inside the steps
INERTIA = np.array([10.0, 5.0, 1.0])


def _angle(L):
    """The angle to the nearest axis, |L_perp| from the two other components (no cancellation)."""
    a = np.abs(L)
    i = int(np.argmax(a))
    return math.atan2(math.hypot(*np.delete(L, i)), a[i])


def _scipy_first_crossings(gain, L0, t_max, max_step=0.1, to_tol=True):
    """First crossings of 1 degree and of ANGLE_TOL from SciPy's located events (DOP853, rtol
    1e-12, atol 1e-14) of the servo equation written out here, the step capped (0.1: some 60
    steps per nutation period) so that no nutation dip escapes SciPy's sign test (uncapped, it
    misses the first dip below 1e-6 rad of the +0.1 run from (0.1, 0.1, 1) by three time
    units). ``to_tol=False``: up to the crossing of 1 degree only."""
    def f(t, L):
        w = L / INERTIA
        return np.array([L[1] * w[2] - L[2] * w[1], L[2] * w[0] - L[0] * w[2],
                         L[0] * w[1] - L[1] * w[0]]) + gain * ((w @ w) * L - (L @ w) * w)

    deg = lambda t, L: _angle(L) - math.radians(1.0)  # noqa: E731
    tol = lambda t, L: _angle(L) - ANGLE_TOL  # noqa: E731
    deg.direction = tol.direction = -1
    (tol if to_tol else deg).terminal = True
    sol = solve_ivp(f, (0.0, t_max), np.asarray(L0, float), method="DOP853", rtol=1e-12,
                    atol=1e-14, events=[deg, tol] if to_tol else [deg], max_step=max_step)
    return tuple(float(ev[0]) for ev in sol.t_events)


@pytest.fixture(scope="module")
def coarse_runs():
    """The six runs at --n-save 400 (the program the command-line test above compiles)."""
    return run_cases(list(PAPER_RUNS), n_save=400)


def test_event_times_are_located_crossings_whatever_the_sampling(coarse_runs):
    """The two short runs (from (0.1, 0.1, 1), both gains): both event times agree with SciPy's
    located events to 1e-6 with 400 saved intervals (a third to three quarters of a time unit
    apart). The +0.1 run from (1, 0.1, 0.1), saved five time units apart (a quarter of its
    nutation period): its time to 1 degree agrees to 1e-6, and reading it off the samples
    (negative control) is off by more than 1e-3."""
    for k in (2, 5):
        res = coarse_runs[k]
        ref = _scipy_first_crossings(res.gain, res.L0, 1.1 * res.t_end)
        for key, t_ref in zip(("time_to_1deg", "time_to_angle_tol"), ref, strict=True):
            assert abs(res.summary[key] / t_ref - 1) < 1e-6, (k, key, res.summary[key], t_ref)
        assert res.summary["time_to_angle_tol"] <= res.t_end
    res = coarse_runs[0]
    (t_ref,) = _scipy_first_crossings(res.gain, res.L0, res.t_end, max_step=0.25, to_tol=False)
    assert abs(res.summary["time_to_1deg"] / t_ref - 1) < 1e-6
    samples = first_crossing(res.traj.t, axis_angle(res.traj.z)[0], math.radians(1.0))
    assert abs(samples / t_ref - 1) > 1e-3


def test_event_times_are_kept_with_the_saved_run(coarse_runs, tmp_path):
    """A saved run carries its located event times: loaded (not recomputed: the file is left
    as it is), it reports them, not a reading of its samples."""
    res = coarse_runs[2]
    path = tmp_path / "run.nc"
    res.traj.save(path)
    stamp = path.stat().st_mtime_ns
    again = run_cases([(res.gain, res.L0)], n_save=400, cache=[path])[0].summary
    assert path.stat().st_mtime_ns == stamp
    angle = axis_angle(res.traj.z)[0]
    for key, thr in (("time_to_1deg", math.radians(1.0)), ("time_to_angle_tol", ANGLE_TOL)):
        assert again[key] == res.summary[key] != first_crossing(res.traj.t, angle, thr)
