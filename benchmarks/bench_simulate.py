"""One trajectory from the command line: ``metriplectic simulate rigid-body ... --json``.

    python benchmarks/bench_simulate.py [--repeat 5]

Whole processes, in this run: the plain SciPy script ``baseline_simulate.py`` (DOP853,
rtol = atol = 1e-13, the same servo-motor to t = 100 with 1001 saved times, JSON on stdout),
then ``metriplectic simulate rigid-body --inertia 10 5 1 --gain 0.1 --L0 0.1 1 0.1 --t-end 100
--n-save 1000 --json`` with an empty compiled-program cache (the first call after installing),
then repeated with the cache filled, and with ``--no-cache``. Medians of ``--repeat``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ARGS = ["simulate", "rigid-body", "--inertia", "10", "5", "1", "--gain", "0.1", "--L0", "0.1",
        "1", "0.1", "--t-end", "100", "--n-save", "1000", "--json"]


def wall(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    py = sys.executable
    cli = [py, "-m", "metriplectic.cli"] + ARGS
    base, first, repeat, nocache = [], [], [], []
    for r in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "METRIPLECTIC_CACHE_DIR": tmp}
            base.append(wall([py, str(HERE / "baseline_simulate.py")], env))
            first.append(wall(cli, env))
            repeat.append(wall(cli, env))
            if r < 2:
                nocache.append(wall(cli + ["--no-cache"], env))
    b = statistics.median(base)
    print(f"plain SciPy script:                 {b:6.2f} s")
    for label, xs, target in (("first call (empty cache)", first, 5),
                              ("repeat call (cache filled)", repeat, 2),
                              ("--no-cache", nocache, None)):
        t = statistics.median(xs)
        goal = f" (target <= {target}x)" if target else ""
        print(f"metriplectic {label:<26} {t:6.2f} s  ratio {t / b:.2f}{goal}")
    print("ratio = metriplectic wall / plain script wall, medians, same run")


if __name__ == "__main__":
    main()
