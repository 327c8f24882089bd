"""Sweeps: ``metriplectic sweep rigid-body`` against a SciPy loop doing the same per start.

    python benchmarks/bench_sweep.py [--starts 4096] [--n-scipy 10]

Per start: integrate the servo-motor (inertia 10, 5, 1; gain 0.1) from a direction on the unit
sphere until L is within 1e-6 rad of an axis (DOP853, rtol 1e-10, atol 1e-12; SciPy with a
terminal event), recording the time to 1 degree (a second event) and the worst energy error.
SciPy runs the first ``--n-scipy`` starts; ``metriplectic sweep`` runs all ``--starts`` as a
fresh process (whole-process wall time, imports included), first with an empty compiled-program
cache and then with it filled. The ratio is per start.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from metriplectic.sweep import fibonacci_sphere

I = np.array([10.0, 5.0, 1.0])


def field(t: float, L: np.ndarray) -> np.ndarray:
    w = L / I
    return np.cross(L, w) + 0.1 * ((w @ w) * L - (L @ w) * w)


def angle(L: np.ndarray) -> float:
    a = np.abs(L)
    par = a.max()
    return float(np.arctan2(np.sqrt(max(L @ L - par * par, 0.0)), par))


def scipy_start(L0: np.ndarray) -> tuple[float, float, float]:
    def aligned(t, L):
        return angle(L) - 1e-6

    def one_degree(t, L):
        return angle(L) - np.radians(1.0)

    aligned.terminal = True
    sol = solve_ivp(field, (0, 1e5), L0, method="DOP853", rtol=1e-10, atol=1e-12,
                    events=[aligned, one_degree], dense_output=False)
    H = 0.5 * np.sum(sol.y**2 / I[:, None], axis=0)
    t1 = sol.t_events[1][0] if len(sol.t_events[1]) else np.nan
    return float(sol.t[-1]), float(t1), float(np.max(np.abs(H / H[0] - 1)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4096)
    ap.add_argument("--n-scipy", type=int, default=10)
    args = ap.parse_args()
    L0 = fibonacci_sphere(args.starts)
    t0 = time.perf_counter()
    sci = [scipy_start(L0[i]) for i in range(args.n_scipy)]
    per_sci = (time.perf_counter() - t0) / args.n_scipy
    print(f"SciPy loop: {per_sci * 1e3:.1f} ms per start ({args.n_scipy} starts)")
    cmd = [sys.executable, "-m", "metriplectic.cli", "sweep", "rigid-body", "--starts",
           str(args.starts), "--json"]
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "METRIPLECTIC_CACHE_DIR": tmp}
        for label in ("cold (empty cache)", "warm (cache filled)"):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
            wall = time.perf_counter() - t0
            per = wall / args.starts
            print(f"metriplectic sweep, {label}: {wall:.2f} s for {args.starts} starts = "
                  f"{per * 1e3:.3f} ms per start -> ratio {per_sci / per:.0f}x")
        from metriplectic.sweep import sweep

        res = sweep(I, 0.1, L0[:args.n_scipy], chunk=args.n_scipy)
    t1 = np.array([s[1] for s in sci])
    print(f"time to 1 degree, SciPy event vs metriplectic (log-interpolated at step ends): "
          f"largest difference {np.nanmax(np.abs(t1 - res['time_to_1deg'])):.2e}")
    print("ratio = SciPy time per start / metriplectic time per start (same run)")


if __name__ == "__main__":
    main()
