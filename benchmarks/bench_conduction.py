"""Conduction-chain benchmark: the matrix-free discrete-gradient step at N = 1e4 and 1e5 cells.

    python benchmarks/bench_conduction.py [--sizes 10000 100000] [--steps 100]

1. Runs exactly ``metriplectic simulate conduction-chain --set N=100000 --method
   discrete-gradient --dt 0.1 --t-end 10 --n-save 10 --out chain.nc`` as a child process (whole
   process cost: import, compilation, run, NetCDF write) and reports its wall time and peak
   resident memory; then checks the saved file: relative energy error (<= 1e-12), entropy
   increments (>= -2 ulp of S) and the temperatures against the exact cosine-mode solution.
2. For each size, in a fresh child process: the time per step of a warm (compiled) run of
   ``--steps`` steps (the same run made once before, to compile), its Newton and Krylov
   iterations and the child's peak memory. The ratio of the time per step at the largest size
   to that at the smallest (the baseline, measured in the same run) is printed; linear cost
   gives 10 for a tenfold N, the requirement is <= 15.
3. The temperature error at t = 10 for dt = 0.1, 0.05, 0.025 (N = 1e4), with the fitted
   log-log slope (the scheme's order, 2).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-c", "import sys; from metriplectic.cli import main; sys.exit(main())"]


def _child_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def child(n: int, steps: int) -> None:
    """Run in a fresh process: a warm-up run (compilation), then the same ``steps`` steps timed.

    The compiled solve is keyed on ``n_steps`` and ``save_every`` (they size its saved rows), so
    the warm-up is the timed run itself; ``compile_s`` is the warm-up's excess over it.
    """
    from metriplectic.integrators.discrete_gradient import solve
    from metriplectic.zoo import get_example

    system, z0 = get_example("conduction-chain").build(N=n)
    t0 = time.perf_counter()
    solve(system, z0, t0=0.0, dt=0.1, n_steps=steps, save_every=steps)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solve(system, z0, t0=0.0, dt=0.1, n_steps=steps, save_every=steps)
    wall = time.perf_counter() - t0
    compile_s = first - wall
    st = res.stats
    print(json.dumps({
        "N": n, "s_per_step": wall / steps, "compile_s": compile_s,
        "newton_per_step": st["newton_iterations_mean"],
        "krylov_per_newton": st.get("krylov_iterations", 0) / st["newton_iterations"],
        "krylov_per_step": st.get("krylov_iterations", 0) / steps,
        "linear_solver": st["linear_solver"],
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }))


def order(n: int, dts: list[float], t_end: float) -> list[float]:
    """Max temperature error at t_end against the exact cosine-mode solution, per dt."""
    from metriplectic.integrators.discrete_gradient import solve
    from metriplectic.zoo import conduction, get_example

    system, z0 = get_example("conduction-chain").build(N=n)
    exact = conduction.temperatures(system, conduction.chain_exact(system, z0, t_end))
    errs = []
    for dt in dts:
        steps = round(t_end / dt)
        res = solve(system, z0, t0=0.0, dt=dt, n_steps=steps, save_every=steps)
        errs.append(float(np.abs(conduction.temperatures(system, res.zs[-1]) - exact).max()))
    return errs


def check_file(path: Path) -> dict[str, float]:
    from metriplectic.trajectory import Trajectory
    from metriplectic.zoo import conduction, get_example

    traj = Trajectory.load(path)
    n = traj.z.shape[-1]
    system, z0 = get_example("conduction-chain").build(N=n)
    S = np.asarray(traj.entropy)
    dS = np.diff(S)
    ulp = np.spacing(np.abs(S[1:]))
    exact = conduction.temperatures(system, conduction.chain_exact(system, z0, traj.t))
    T = conduction.temperatures(system, traj.z)
    return {
        "energy_rel_err": float(np.max(traj.energy_error())),
        "min_dS_in_ulp": float(np.min(dS / ulp)),
        "T_err": float(np.abs(T - exact).max()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.steps)
        return

    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "chain.nc"
        cmd = [*CLI, "simulate", "conduction-chain", "--set", "N=100000", "--method",
               "discrete-gradient", "--dt", "0.1", "--t-end", "10", "--n-save", "10",
               "--out", str(out)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, env=env)
        cli_wall = time.perf_counter() - t0
        cli_rss = _child_rss_mb()  # the first child: this command alone
        checks = check_file(out)
    print("metriplectic simulate conduction-chain --set N=100000 --method discrete-gradient "
          "--dt 0.1 --t-end 10 --n-save 10 --out chain.nc")
    print(f"  wall {cli_wall:.1f} s (whole process), peak RSS {cli_rss:.0f} MB (limit 1024)")
    print(f"  max relative energy error {checks['energy_rel_err']:.2e} (limit 1e-12); "
          f"smallest entropy increment {checks['min_dS_in_ulp']:.3g} ulp (limit -2); "
          f"max |T - T_exact| {checks['T_err']:.2e}")

    rows = []
    for n in args.sizes:
        proc = subprocess.run([sys.executable, __file__, "--child", str(n), "--steps",
                               str(args.steps)], check=True, env=env, capture_output=True,
                              text=True)
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    print(f"\n{'N':>8} {'s/step':>9} {'compile s':>10} {'Newton/step':>12} "
          f"{'Krylov/Newton':>14} {'peak MB':>8}  ({args.steps} warm steps, dt = 0.1)")
    for r in rows:
        print(f"{r['N']:>8} {r['s_per_step']:>9.4f} {r['compile_s']:>10.1f} "
              f"{r['newton_per_step']:>12.2f} {r['krylov_per_newton']:>14.1f} "
              f"{r['peak_mb']:>8.0f}")
    base, big = rows[0], rows[-1]
    print(f"time per step ratio N={big['N']} / N={base['N']}: "
          f"{big['s_per_step'] / base['s_per_step']:.2f} (N ratio {big['N'] / base['N']:g}, "
          "limit 15 for a tenfold N)")

    dts = [0.1, 0.05, 0.025]
    errs = order(10_000, dts, 10.0)
    slope = float(np.polyfit(np.log(dts), np.log(errs), 1)[0])
    print("\ntemperature error at t = 10 vs the exact cosine modes (N = 10000): "
          + ", ".join(f"dt={d:g}: {e:.3e}" for d, e in zip(dts, errs))
          + f"; fitted order {slope:.3f}")


if __name__ == "__main__":
    main()
