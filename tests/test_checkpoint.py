"""Killed runs lose nothing: checkpoints are valid files; a resumed run equals a whole one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

import metriplectic as m
from metriplectic.checkpoint import CheckpointError, integrate_checkpointed, read_checkpoint
from metriplectic.cli import main
from metriplectic.zoo.rigid_body import rigid_body

L0 = [0.1, 1.0, 0.1]


class _Killed(Exception):
    pass


def _dying_after(k):
    calls = {"n": 0}

    def integrate_fn(*args, **kwargs):
        if calls["n"] == k:
            raise _Killed
        calls["n"] += 1
        return m.integrate(*args, **kwargs)

    return integrate_fn


@pytest.mark.parametrize("method", ["discrete-gradient", "dopri8"])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, method):
    system = rigid_body()
    kw = dict(method=method, dt=0.01 if method == "discrete-gradient" else None, n_save=40,
              segment_saves=8)
    whole = integrate_checkpointed(system, L0, 4.0, out=tmp_path / "whole.nc", **kw)
    part = tmp_path / "part.nc"
    with pytest.raises(_Killed):
        integrate_checkpointed(system, L0, 4.0, out=part, integrate_fn=_dying_after(2), **kw)
    traj, record, complete = read_checkpoint(part)
    assert not complete and traj.t.shape == (17,) and record["method"] == method
    resumed = integrate_checkpointed(system, L0, 4.0, out=part, resume=True, **kw)
    np.testing.assert_array_equal(resumed.z, whole.z)  # bit for bit
    np.testing.assert_array_equal(resumed.t, whole.t)
    assert resumed.stats["resumed_from_t"] == pytest.approx(1.6)
    assert read_checkpoint(part)[2]
    # and both are the run itself: against one unsegmented call (the fixed step to round-off;
    # the adaptive one to its global error, its step-size controller restarting per segment)
    plain = m.integrate(system, L0, 4.0, method=method, dt=kw["dt"], n_save=40)
    atol = 1e-13 if method == "discrete-gradient" else 1e-10
    np.testing.assert_allclose(whole.z, plain.z, rtol=0, atol=atol)
    if method == "discrete-gradient":
        assert whole.stats["steps"] == plain.stats["steps"] == 400
        assert whole.energy_error().max() < 1e-14
        # the solver's counters are those of the whole run, not of its last segment
        assert whole.stats["segments"] == 5
        for key in ("iterations", "iterations_max", "iterations_mean", "newton_iterations_mean"):
            assert whole.stats[key] == pytest.approx(plain.stats[key], rel=0.05), key


def test_resume_refuses_a_checkpoint_of_another_run(tmp_path):
    system = rigid_body()
    out = tmp_path / "x.nc"
    with pytest.raises(_Killed):
        integrate_checkpointed(system, L0, 2.0, out=out, method="discrete-gradient", dt=0.01,
                               n_save=20, segment_saves=5, integrate_fn=_dying_after(1))
    with pytest.raises(CheckpointError, match="differs in: dt"):
        integrate_checkpointed(system, L0, 2.0, out=out, method="discrete-gradient", dt=0.02,
                               n_save=20, segment_saves=5, resume=True)
    (tmp_path / "junk.nc").write_text("not netcdf")
    with pytest.raises(CheckpointError, match="cannot read"):
        integrate_checkpointed(system, L0, 2.0, out=tmp_path / "junk.nc", resume=True,
                               method="discrete-gradient", dt=0.01, n_save=20)


def test_a_run_without_states_hands_back_its_end_state():
    """``save_states=False`` keeps the state at the end (``z_final``), on a diffrax method
    (the scheme's own saving: the checkpoint test below): the last state of the same run with
    its states, to round-off (the two programs differ in their save function); the negative
    control: the state one saved row before is not it."""
    system = rigid_body()
    kw = dict(method="dopri8", n_save=10, observables={"L2": lambda z: z @ z})
    full = m.integrate(system, L0, 1.0, **kw)
    bare = m.integrate(system, L0, 1.0, save_states=False, **kw)
    assert bare.z is None and bare.z_final.shape == (3,)
    atol = 4 * np.finfo(float).eps
    np.testing.assert_allclose(bare.z_final, full.z[-1], rtol=0, atol=atol)
    np.testing.assert_allclose(bare.observables["L2"], full.observables["L2"], rtol=0,
                               atol=atol)
    assert np.max(np.abs(bare.z_final - full.z[-2])) > 1e-3


def test_an_observables_only_checkpoint_resumes_bit_for_bit(tmp_path):
    """``integrate_checkpointed(save_states=False)``: the file holds the rows' observables, H
    and S and the last state alone; killed and resumed, the run equals an uninterrupted one
    bit for bit (rows and end state), a resume with another ``record`` entry is refused naming
    it, and (negative control) a resume from a file whose last state was altered does not
    reproduce the run."""
    system = rigid_body()
    kw = dict(method="discrete-gradient", dt=0.01, n_save=20, segment_saves=5,
              observables={"L2": lambda z: z @ z, "L": lambda z: z}, save_states=False,
              record={"option": 1})
    whole = integrate_checkpointed(system, L0, 2.0, out=tmp_path / "whole.nc", **kw)
    with_states = m.integrate(system, L0, 2.0, method="discrete-gradient", dt=0.01, n_save=20)
    np.testing.assert_allclose(whole.observables["L"], with_states.z, rtol=0, atol=1e-14)
    np.testing.assert_allclose(whole.z_final, with_states.z[-1], rtol=0, atol=1e-14)
    assert whole.z is None and np.max(np.abs(whole.z_final - with_states.z[-2])) > 1e-3
    part = tmp_path / "part.nc"
    with pytest.raises(_Killed):
        integrate_checkpointed(system, L0, 2.0, out=part, integrate_fn=_dying_after(2), **kw)
    with xr.open_dataset(part, engine="h5netcdf") as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] == 11
        assert "state" not in ds and ds["final_state"].shape == (3,)
        assert ds["L"].shape == (11, 3)
    with pytest.raises(CheckpointError, match="differs in: option"):
        integrate_checkpointed(system, L0, 2.0, out=part, resume=True,
                               **{**kw, "record": {"option": 2}})
    bad = tmp_path / "bad.nc"
    with xr.open_dataset(part, engine="h5netcdf") as ds:
        altered = ds.load()
    altered["final_state"] = altered["final_state"] * (1 + 1e-9)
    altered.to_netcdf(bad, engine="h5netcdf")
    resumed = integrate_checkpointed(system, L0, 2.0, out=part, resume=True, **kw)
    for got, want in ((resumed.observables["L"], whole.observables["L"]),
                      (resumed.energy, whole.energy), (resumed.entropy, whole.entropy),
                      (resumed.z_final, whole.z_final), (resumed.t, whole.t)):
        np.testing.assert_array_equal(got, want)  # bit for bit
    assert resumed.z is None and resumed.stats["resumed_from_t"] == pytest.approx(1.0)
    again = read_checkpoint(part)[0]  # a finished file reads back with its end state
    np.testing.assert_array_equal(again.z_final, whole.z_final)
    off = integrate_checkpointed(system, L0, 2.0, out=bad, resume=True, **kw)
    assert np.max(np.abs(off.z_final - whole.z_final)) > 1e-12


def test_sigkill_mid_run_then_resume(tmp_path, capsys):
    out = tmp_path / "run.nc"
    args = ["simulate", "rigid-body", "--method", "discrete-gradient", "--dt", "0.002",
            "--t-end", "40", "--n-save", "400", "--out", str(out)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "metriplectic.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    with xr.open_dataset(out, engine="h5netcdf") as ds:  # a valid file, marked incomplete
        assert int(ds.attrs["complete"]) == 0
        n_rows = ds.sizes["time"]
    assert 1 < n_rows < 401
    assert main(args + ["--resume"]) == 0
    resumed = m.Trajectory.load(out)
    capsys.readouterr()
    fresh = tmp_path / "fresh.nc"
    assert main(args[:-1] + [str(fresh)]) == 0
    whole = m.Trajectory.load(fresh)
    np.testing.assert_array_equal(resumed.z, whole.z)  # bit for bit
    assert resumed.stats["resumed_from_t"] > 0
    assert not list(tmp_path.glob(".*.part"))
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert int(ds.attrs["complete"]) == 1


# ---------------------------------------------------------------- metriplectic landau
def _interrupt_after_writes(monkeypatch, k):
    """Make a run die right after its k-th atomic file write (a kill between two segments of
    :func:`metriplectic.checkpoint.integrate_checkpointed`)."""
    import contextlib

    import metriplectic.io as io

    real, calls = io.atomic_path, {"n": 0}

    @contextlib.contextmanager
    def dying(*args, **kwargs):
        with real(*args, **kwargs) as tmp:
            yield tmp
        calls["n"] += 1
        if calls["n"] == k:
            raise _Killed

    monkeypatch.setattr(io, "atomic_path", dying)


@pytest.mark.parametrize("method", ["discrete-gradient", "heun"])
def test_landau_interrupted_run_resumes_bit_for_bit(tmp_path, monkeypatch, method):
    from metriplectic.checkpoint import read_checkpoint
    from metriplectic.landau.driver import setup, simulate

    p = setup("bkw2d", 6)
    args = (p, method, 0.01, 0.6, 7)
    whole = simulate(*args, checkpoint=tmp_path / "whole.nc")
    part = tmp_path / "part.nc"
    with monkeypatch.context() as mp_:
        _interrupt_after_writes(mp_, 3)
        with pytest.raises(_Killed):
            simulate(*args, checkpoint=part)
    traj, _, complete = read_checkpoint(part, "landau")
    assert not complete and traj.t.shape[0] == 4  # t0 and three saved intervals
    resumed = simulate(*args, checkpoint=part, resume=True)
    np.testing.assert_array_equal(resumed.v, whole.v)  # bit for bit
    assert resumed.trajectory.stats["resumed_from_t"] == pytest.approx(0.3)
    # the checkpointed run is the run itself: Heun's method written out, step by step
    if method == "heun":
        f, v, rows = p.compiled("field"), np.asarray(p.v0), [np.asarray(p.v0)]
        for step in range(1, 61):
            k1 = np.asarray(f(v))
            v = v + 0.005 * (k1 + np.asarray(f(v + 0.01 * k1)))
            if step % 10 == 0:
                rows.append(v)
        np.testing.assert_allclose(whole.v, np.stack(rows), rtol=0, atol=1e-13)
    else:
        assert whole.obs["energy_error_max"] < 1e-14
    with pytest.raises(CheckpointError, match="differs in: dt"):
        simulate(p, method, 0.02, 0.6, 7, checkpoint=part, resume=True)


def test_landau_cli_resume_and_refusals(tmp_path, capsys, monkeypatch):
    out = tmp_path / "l.nc"
    argv = ["landau", "bkw2d", "--n", "6", "--t-end", "0.6", "--n-save", "6", "--out", str(out)]
    with monkeypatch.context() as mp_:
        _interrupt_after_writes(mp_, 2)
        with pytest.raises(_Killed):
            main(argv)
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert int(ds.attrs["complete"]) == 0 and ds.sizes["time"] == 3
    assert main([*argv, "--resume", "--json"]) == 0
    resumed = capsys.readouterr().out
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert int(ds.attrs["complete"]) == 1 and ds.sizes["time"] == 7
        v_resumed = np.asarray(ds["velocity"])
    fresh = tmp_path / "fresh.nc"
    assert main([*argv[:-1], str(fresh), "--json"]) == 0
    assert capsys.readouterr().out.split('"stats"')[0] == resumed.split('"stats"')[0]
    with xr.open_dataset(fresh, engine="h5netcdf") as ds:
        np.testing.assert_array_equal(np.asarray(ds["velocity"]), v_resumed)
    for bad, needle in ((["landau", "bkw2d", "--resume"], "--resume: needs --out"),
                        (["landau", "bkw2d", "--out", ""], "--out"),
                        ([*argv[:6], "--n-save", "4", "--out", str(out), "--resume"],
                         "differs in: n_save")):
        try:
            code = main(bad)
        except SystemExit as exc:  # argparse's own errors exit directly
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- metriplectic vlasov
def test_vlasov_cli_killed_and_resumed_equals_an_uninterrupted_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "v.nc"
    argv = ["vlasov", "landau-damping", "--particles", "1024", "--cells", "16", "--alpha", "0.1",
            "--t-end", "1.6", "--out", str(out)]  # the carry (x, v, E) is the same with collisions
    with monkeypatch.context() as mp_:
        _interrupt_after_writes(mp_, 3)  # 16 steps in segments of 1: killed after a few
        with pytest.raises(_Killed):
            main(argv)
    with xr.open_dataset(out, engine="h5netcdf") as ds:  # t = 0, some steps, the last state
        assert int(ds.attrs["complete"]) == 0 and 2 <= ds.sizes["time"] < 17
        assert ds["final_x"].shape == (1024,) and "x" not in ds
    assert main([*argv, "--resume"]) == 0
    fresh = tmp_path / "fresh.nc"
    assert main([*argv[:-1], str(fresh)]) == 0
    capsys.readouterr()
    with xr.open_dataset(out, engine="h5netcdf") as a, xr.open_dataset(fresh,
                                                                       engine="h5netcdf") as b:
        assert int(a.attrs["complete"]) == 1 and a.sizes["t"] == 17
        for name in ("energy", "entropy", "momentum", "mode1_abs", "state_v", "state_x"):
            np.testing.assert_array_equal(a[name].values, b[name].values)  # bit for bit
        np.testing.assert_array_equal(a.attrs["fit_gamma"], b.attrs["fit_gamma"])  # NaN: no fit
        kept = {k: a[k].values for k in a.data_vars}
    assert main([*argv, "--resume"]) == 0  # finished: read back, not rerun, the file the same
    assert "already complete" in capsys.readouterr().err
    with xr.open_dataset(out, engine="h5netcdf") as a:
        for name, value in kept.items():
            np.testing.assert_array_equal(a[name].values, value, err_msg=name)
    for bad, needle in (([*argv[:-2], "--resume"], "--resume: needs --out"),
                        ([*argv[:-2], "--out", ""], "--out"),
                        ([*argv[:-3], "1.2", "--out", str(out), "--resume"], "differs in: steps")):
        try:
            code = main(bad)
        except SystemExit as exc:
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
