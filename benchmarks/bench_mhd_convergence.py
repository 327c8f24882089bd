"""Orszag-Tang convergence of ``metriplectic mhd orszag-tang`` (defaults: n = 128,
dt = 0.005, nu = eta = 0.01, t_end = 3, records every 0.01, ``--method dg``), run as a user
runs it (the command line, ``--json``)::

    .venv/bin/python benchmarks/bench_mhd_convergence.py [--t-end 3] [--fine 256] [--full]
        [--keep DIR]

Against the default: ``--method rk4`` on the same grid and step (fourth order in time, its
time error far below the discrete gradient's second-order one: the difference is the default's
time error), ``--method rk4`` on the finer grid (the difference from the same-grid rk4 run is
the grid error); with ``--full`` also the discrete gradient on the finer grid and at half the
step (an hour more on two loaded cores).

Prints a markdown table: E_K, E_M and the internal energy at t = 1, 2, 3, the peak of <j^2>
and its time (the record's, and the vertex of the parabola through the three records around
it), the largest relative energy error, and the first-law balance max_t |dE_int + dE_K + dE_M|
/ H(0) (the internal energy gained equals the mechanical energy lost); then the time and grid
differences, relative. ``--keep DIR`` stores each run's JSON there and reuses a stored one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np


def _run(args: list[str], keep: str | None) -> dict:
    exe = os.path.join(os.path.dirname(sys.executable), "metriplectic")
    cmd = [exe, "mhd", "orszag-tang", "--json", *args]
    path = (os.path.join(keep, "orszag-tang" + "".join(args).replace("--", "_") + ".json")
            if keep else None)
    start = time.perf_counter()
    if path and os.path.isfile(path):
        with open(path) as fh:
            out = fh.read()
    else:
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        if path:
            os.makedirs(keep, exist_ok=True)
            with open(path, "w") as fh:
                fh.write(out)
    rep = json.loads(out)
    rep["_wall"] = time.perf_counter() - start
    rep["_cmd"] = " ".join(["metriplectic", *cmd[1:]])
    return rep


def _summary(rep: dict, times: list[float]) -> dict:
    t = np.asarray(rep["t"])
    row = {}
    for name in ("kinetic_energy", "magnetic_energy", "internal_energy"):
        v = np.asarray(rep[name])
        for tt in times:
            row[f"{name}({tt:g})"] = float(v[np.argmin(np.abs(t - tt))])
    j2 = np.asarray(rep["current_mean_square"])
    i = int(np.argmax(j2))
    row["peak <j^2>"] = float(j2[i])
    row["t_peak (record)"] = float(t[i])
    if 0 < i < len(t) - 1:  # vertex of the parabola through the three records
        y0, y1, y2 = j2[i - 1:i + 2]
        h = t[i + 1] - t[i]
        row["t_peak (parabola)"] = float(t[i] + 0.5 * h * (y0 - y2) / (y0 - 2 * y1 + y2))
    H = np.asarray(rep["energy"])
    row["max |H-H0|/H0"] = float(np.max(np.abs(H - H[0])) / abs(H[0]))
    mech = np.asarray(rep["kinetic_energy"]) + np.asarray(rep["magnetic_energy"])
    dint = np.asarray(rep["internal_energy"]) - rep["internal_energy"][0]
    row["first law |dE_int + dE_mech|/H0"] = float(
        np.max(np.abs(dint + (mech - mech[0]))) / abs(H[0]))
    row["min dS"] = float(np.min(np.diff(np.asarray(rep["entropy"]))))
    row["steps"] = rep["steps"]
    row["wall s"] = rep["_wall"]
    return row


def _diff(row: dict, ref: dict) -> dict:
    keys = [k for k in ref if "(" in k and "record" not in k and "first" not in k
            or k == "peak <j^2>"]
    return {k: (row[k] - ref[k]) / abs(ref[k]) for k in keys}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--fine", type=int, default=256, help="the finer grid (default 256)")
    ap.add_argument("--full", action="store_true",
                    help="also dg on the finer grid and dg at half the step")
    ap.add_argument("--keep", default=None, help="folder for each run's JSON (reused)")
    a = ap.parse_args()
    te = ["--t-end", f"{a.t_end:g}"]
    fine = ["--grid", str(a.fine)]
    variants = [("dg 128^2, dt 0.005 (default)", []),
                ("rk4 128^2, dt 0.005", ["--method", "rk4"]),
                (f"rk4 {a.fine}^2, dt 0.005", [*fine, "--method", "rk4"])]
    if a.full:
        variants += [(f"dg {a.fine}^2", fine),
                     ("dg 128^2, dt 0.0025", ["--dt", "0.0025", "--save-every", "4"])]
    times = [tt for tt in (1.0, 2.0, 3.0) if tt <= a.t_end + 1e-9]
    rows = []
    for name, args in variants:
        rep = _run([*args, *te], a.keep)
        rows.append((name, rep["_cmd"], _summary(rep, times)))
        print(f"done: {rep['_cmd']} ({rep['_wall']:.0f} s)", file=sys.stderr, flush=True)
    keys = list(rows[0][2])
    print("| quantity | " + " | ".join(r[0] for r in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for key in keys:
        print(f"| {key} | " + " | ".join(f"{r[2][key]:.6g}" for r in rows) + " |")
    print()
    pairs = [("time error of the default (dg - rk4, 128^2)", rows[0], rows[1]),
             (f"grid error at 128^2 (rk4 128^2 - rk4 {a.fine}^2)", rows[1], rows[2])]
    if a.full:
        pairs += [(f"dg 128^2 - dg {a.fine}^2", rows[0], rows[3]),
                  ("dg dt 0.005 - dg dt 0.0025", rows[0], rows[4])]
    for label, (_, _, row), (_, _, ref) in pairs:
        d = _diff(row, ref)
        worst = max(d, key=lambda k: abs(d[k]))
        dt_peak = row["t_peak (parabola)"] - ref["t_peak (parabola)"]
        print(f"{label}: largest relative {d[worst]:+.1e} ({worst}); peak time "
              f"{dt_peak:+.4f}; " + ", ".join(f"{k} {v:+.1e}" for k, v in d.items()))
    for name, cmd, _ in rows:
        print(f"  {name}: {cmd}")


if __name__ == "__main__":
    main()
