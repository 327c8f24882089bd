"""The first (cold) run of `metriplectic landau` against the package's own loop of before.

    python benchmarks/bench_landau_compile.py [--before /tmp/landau_before/src] [--runs all]
                                              [--repeat 1]

Each run is a whole `metriplectic landau CASE ... --json` process with a fresh, empty program
cache (``METRIPLECTIC_CACHE_DIR`` a new temporary folder, so JAX's cache beside it is empty too):
import, tracing, compilation, stepping and the diagnostics, as a user's first run of a new
set-up pays them. Its processor time (user + system of the child, from
``resource.getrusage(RUSAGE_CHILDREN)``) is printed for the current source and, with
``--before``, for the package's own Newton-GMRES loop (the parent of the revision that removed
``src/metriplectic/landau/step.py``, unpacked with
``git archive <sha> | tar -x -C /tmp/landau_before``: pass its ``src`` folder), the two of each
case run back to back (``--repeat`` alternations), and the ratio now / before. Without
``--before`` the ratio is taken to the stored times of that loop (:data:`STORED`, measured on
this project's two-core machine under load: a rough baseline only). The machine may be shared:
compare processor times measured side by side, not wall times.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The runs of docs/performance.md ("Landau on the engine"): name -> command-line arguments.
RUNS = {
    "bkw2d": ["bkw2d"],
    "coulomb": ["coulomb-two-gaussians", "--n", "16", "--dt", "0.05", "--t-end", "1"],
    "bkw3d": ["bkw3d", "--n", "8", "--dt", "0.05", "--t-end", "6.5"],
}
#: The own loop's processor seconds of docs/performance.md (two shared cores, load 10-16).
STORED = {"bkw2d": 62.7, "coulomb": 18.6, "bkw3d": 22.0}
SRC = Path(__file__).resolve().parents[1] / "src"


def cold_run(args: list[str], src: Path) -> tuple[float, float]:
    """(processor s, wall s) of one `landau` process on ``src`` with an empty program cache."""
    with tempfile.TemporaryDirectory(prefix="landau-cold-") as tmp:
        env = dict(os.environ, PYTHONPATH=str(src), METRIPLECTIC_CACHE_DIR=str(Path(tmp) / "c"))
        env.pop("METRIPLECTIC_NO_CACHE", None)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "metriplectic.cli", "landau", *args, "--json"],
                       env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, default=None,
                    help="the src folder of the unpacked old source (default: stored times)")
    ap.add_argument("--runs", default="all", help=f"comma-separated of {list(RUNS)} or all")
    ap.add_argument("--repeat", type=int, default=1, help="alternations per case")
    a = ap.parse_args(argv)
    names = list(RUNS) if a.runs == "all" else a.runs.split(",")
    old = a.before
    if old is not None and not (old / "metriplectic" / "landau" / "step.py").exists():
        print(f"--before: {old} holds no metriplectic/landau/step.py; using the stored times")
        old = None
    print(f"load average {os.getloadavg()[0]:.1f}; processor s (wall s), cold program cache")
    print("| run | own loop, before | engine, now | now / before |")
    print("|---|---|---|---|")
    for name in names:
        now, before = [], []
        for _ in range(a.repeat):
            if old is not None:
                before.append(cold_run(RUNS[name], old))
            now.append(cold_run(RUNS[name], SRC))
        cpu_now = min(c for c, _ in now)
        wall_now = min(w for _, w in now)
        if old is not None:
            cpu_before = min(c for c, _ in before)
            ref = f"{cpu_before:.1f} ({min(w for _, w in before):.0f})"
        else:
            cpu_before = STORED[name]
            ref = f"{cpu_before:.1f} (stored)"
        print(f"| `landau {' '.join(RUNS[name])}` | {ref} | {cpu_now:.1f} ({wall_now:.0f}) | "
              f"{cpu_now / cpu_before:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
