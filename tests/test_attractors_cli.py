"""``metriplectic attractor``: the JSON contract, the NetCDF file, and bad input as one line with
exit code 2 (no traceback, no partial file)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from metriplectic.cli import main


def _run(capsys, *argv):
    try:
        code = main(["attractor", *argv])
    except SystemExit as exc:  # argparse's own one-line errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_a_plane_never_crossed_exits_2_and_leaves_no_file(capsys, tmp_path):
    out_file = tmp_path / "x.nc"
    code, _, err = _run(capsys, "lorenz", "--poincare", "z=80", "--t-end", "8",
                        "--transient", "0", "--out", str(out_file))
    assert code == 2 and err.count("\n") == 1 and "never crosses z=80" in err
    assert not out_file.exists()


def test_a_guess_that_does_not_converge_exits_2(capsys):
    code, _, err = _run(capsys, "van-der-pol", "--periodic-orbit", "--z0", "3", "0",
                        "--guess-period", "3")
    assert code == 2 and err.count("\n") == 1 and "--periodic-orbit" in err


def test_json_and_netcdf_of_a_spectrum_and_budget(capsys, tmp_path):
    import xarray as xr

    path = tmp_path / "vdp.nc"
    code, out, _ = _run(capsys, "van-der-pol", "--lyapunov", "--budget", "--t-end", "40",
                        "--transient", "20", "--json", "--out", str(path))
    assert code == 0
    res = json.loads(out)
    lam, err = res["lyapunov"], res["lyapunov_error"]
    assert len(lam) == len(err) == 2 and lam[0] >= lam[1]
    # a limit cycle: lambda_1 = 0 (within the block error), lambda_2 = mean divergence < 0
    assert abs(lam[0]) < 5 * err[0] + 1e-3 and lam[1] < -0.5
    assert res["lyapunov_sum"] == pytest.approx(res["divergence_mean"], abs=1e-8)
    # lambda_1 = 0 up to its error: D_KY is 1 (lambda_1 >= 0) or 0 (just below), never more
    assert 0.0 <= res["kaplan_yorke"] <= 1.01
    b = res["budget"]
    assert set(b) >= {"poisson", "dissipative", "forcing", "total"}
    assert b["total"] == pytest.approx(b["poisson"] + b["dissipative"] + b["forcing"])
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["command"] == "attractor" and "mu" in json.loads(ds.attrs["parameters"])
        np.testing.assert_allclose(ds["lyapunov"].values, lam)
        assert ds.attrs["version"]


def test_json_of_a_periodic_orbit(capsys, tmp_path):
    code, out, _ = _run(capsys, "van-der-pol", "--periodic-orbit", "--json", "--plot",
                        str(tmp_path / "figs"))
    assert code == 0
    res = json.loads(out)
    assert res["period"] == pytest.approx(6.6632868593, rel=1e-9)
    assert res["amplitude"] == pytest.approx(2.0086198609, rel=1e-9)
    mods = [np.hypot(*m) for m in res["floquet"]]
    assert all(len(m) == 2 for m in res["floquet"]) and mods == sorted(mods, reverse=True)
    assert (tmp_path / "figs" / "periodic_orbit.png").stat().st_size > 0


def test_json_of_a_scan(capsys):
    # the grid and times of tests/test_attractors.py's fixture (rho = 10, 28): one program
    code, out, _ = _run(capsys, "lorenz", "--scan", "rho=10:28:2", "--t-end", "200",
                        "--transient", "50", "--json")
    assert code == 0
    scan = json.loads(out)["scan"]
    assert scan["parameter"] == "rho" and scan["values"] == [10.0, 28.0]
    assert len(scan["lyapunov"]) == 2 and all(len(s) == 3 for s in scan["lyapunov"])
    assert len(scan["lyapunov_error"]) == 2
    # a stable focus at rho = 10, chaos at rho = 28
    assert scan["lyapunov"][0][0] < -0.5 and scan["lyapunov"][1][0] > 0.7
    # the same grid and one more value on a Dask cluster, in chunks of two (the last padded),
    # i.e. the same program (compiled again by the worker, which receives the system
    # serialised): 10 and 28 come out as here, bit for bit
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        code, out, err = _run(capsys, "lorenz", "--scan", "rho=10:28:3", "--chunk", "2",
                              "--t-end", "200", "--transient", "50", "--json", "--scheduler",
                              cluster.scheduler_address)
    assert code == 0, err
    there = json.loads(out)["scan"]
    assert there["values"] == [10.0, 19.0, 28.0]
    for key in ("lyapunov", "lyapunov_error", "kaplan_yorke"):
        assert [there[key][0], there[key][2]] == scan[key], key


def test_an_unreachable_scheduler_is_one_line(capsys):
    pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, _, err = _run(capsys, "lorenz", "--scan", "rho=10:28:2", "--scheduler",
                            "tcp://127.0.0.1:1")
    assert code == 2 and err.count("\n") == 1 and "--scheduler" in err, err
