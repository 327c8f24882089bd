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
