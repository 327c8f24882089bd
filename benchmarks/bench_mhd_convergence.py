"""Orszag-Tang convergence of ``metriplectic mhd orszag-tang`` (defaults: n = 128,
dt = 0.005, nu = eta = 0.01, t_end = 3, records every 0.01) against a finer grid (256^2) and a
halved step, run as a user runs them (the command line, ``--json``)::

    .venv/bin/python benchmarks/bench_mhd_convergence.py [--t-end 3] [--fine 256]

Prints a markdown table: E_K, E_M and the internal energy at t = 1, 2, 3, the peak of <j^2>
and its time (the record's, and the vertex of the parabola through the three records around
it), the largest relative energy error, and the first-law balance max_t |dE_int + dE_K + dE_M|
/ H(0) (the internal energy gained equals the mechanical energy lost); then the differences of
each variant from the default, relative. Each run's JSON is kept in ``--keep DIR`` if given.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np


def _run(args: list[str], keep: str | None, tag: str) -> dict:
    exe = os.path.join(os.path.dirname(sys.executable), "metriplectic")
    cmd = [exe, "mhd", "orszag-tang", "--json", *args]
    start = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    rep = json.loads(out)
    rep["_wall"] = time.perf_counter() - start
    rep["_cmd"] = " ".join(["metriplectic", *cmd[1:]])
    if keep:
        os.makedirs(keep, exist_ok=True)
        with open(os.path.join(keep, f"{tag}.json"), "w") as fh:
            fh.write(out)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--fine", type=int, default=256, help="the finer grid (default 256)")
    ap.add_argument("--keep", default=None, help="folder for each run's JSON")
    a = ap.parse_args()
    te = ["--t-end", f"{a.t_end:g}"]
    variants = [("default (128^2, dt 0.005)", []),
                (f"{a.fine}^2", ["--grid", str(a.fine)]),
                ("dt 0.0025", ["--dt", "0.0025", "--save-every", "4"])]
    times = [tt for tt in (1.0, 2.0, 3.0) if tt <= a.t_end + 1e-9]
    rows = []
    for k, (name, args) in enumerate(variants):
        rep = _run([*args, *te], a.keep, f"run{k}")
        rows.append((name, rep["_cmd"], _summary(rep, times)))
        print(f"done: {rep['_cmd']} ({rep['_wall']:.0f} s)", file=sys.stderr, flush=True)
    keys = list(rows[0][2])
    print("| quantity | " + " | ".join(r[0] for r in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for key in keys:
        print(f"| {key} | " + " | ".join(f"{r[2][key]:.6g}" for r in rows) + " |")
    print()
    print("relative difference from the default:")
    for name, _, row in rows[1:]:
        diffs = {k: (row[k] - rows[0][2][k]) / abs(rows[0][2][k]) for k in keys
                 if "(" in k and "first law" not in k or k == "peak <j^2>"}
        worst = max(diffs, key=lambda k: abs(diffs[k]))
        print(f"  {name}: largest {diffs[worst]:+.2e} ({worst}); "
              + ", ".join(f"{k} {v:+.1e}" for k, v in diffs.items()))
    for name, cmd, _ in rows:
        print(f"  {name}: {cmd}")


if __name__ == "__main__":
    main()
