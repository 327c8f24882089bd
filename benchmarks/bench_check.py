"""``metriplectic check`` on the so(3)^K servo chain of examples/so3_chain.py (probe path).

    python benchmarks/bench_check.py [--K 1000 10000] [--samples 8]

Each K runs as its own process, ``metriplectic check FILE.py:NAME`` exactly as a user types it
(import, compilation, the checks and the printed table included), and reports its wall time and
its peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss`` at exit). The baseline,
measured in the same run, is the same command on the 3-component servo-motor
(examples/custom_casimir.py:make, dense path): the ratios say what the large system adds. The
target is K = 10^4 (n = 3*10^4) in under a minute on 2 cores, with memory linear in n (the
growth from K = 10^3 to 10^4 of the memory above the baseline is at most about ten-fold).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Runs the CLI in-process and prints its exit status and peak RSS (kB on Linux) on stderr.
RUNNER = (
    "import resource, sys\n"
    "from metriplectic.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "print('BENCH', rc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
)


def run(argv: list[str]) -> dict:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", RUNNER, *argv], capture_output=True, text=True,
                          env=os.environ.copy(), check=False)
    wall = time.perf_counter() - start
    line = [ln for ln in proc.stderr.splitlines() if ln.startswith("BENCH ")]
    if not line:
        raise RuntimeError(f"benchmark run failed: {proc.stderr[-2000:]}")
    _, rc, rss = line[-1].split()
    verdict = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    return {"rc": int(rc), "seconds": wall, "peak_rss_mb": int(rss) / 1024, "verdict": verdict}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--K", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--json", action="store_true", help="print the table as JSON too")
    args = ap.parse_args()

    base = run(["check", str(ROOT / "examples" / "custom_casimir.py") + ":make",
                "--samples", str(args.samples)])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for K in args.K:
            wrapper = Path(tmp) / f"chain_{K}.py"
            wrapper.write_text(
                "import importlib.util\n"
                f"spec = importlib.util.spec_from_file_location('so3_chain', "
                f"{str(ROOT / 'examples' / 'so3_chain.py')!r})\n"
                "mod = importlib.util.module_from_spec(spec)\n"
                "spec.loader.exec_module(mod)\n"
                f"def chain():\n    return mod.make({K})\n"
            )
            r = run(["check", f"{wrapper}:chain", "--samples", str(args.samples)])
            r.update(K=K, n=3 * K)
            rows.append(r)

    print(f"baseline (3-component servo, dense): {base['seconds']:.1f} s, "
          f"{base['peak_rss_mb']:.0f} MB peak RSS, exit {base['rc']}")
    print(f"{'K':>7} {'n':>7} {'seconds':>8} {'x base':>7} {'peak MB':>8} {'MB - base':>9} "
          f"{'exit':>4}  verdict")
    for r in rows:
        extra = r["peak_rss_mb"] - base["peak_rss_mb"]
        print(f"{r['K']:>7} {r['n']:>7} {r['seconds']:>8.1f} {r['seconds'] / base['seconds']:>7.2f}"
              f" {r['peak_rss_mb']:>8.0f} {extra:>9.0f} {r['rc']:>4}  {r['verdict']}")
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        grow = (b["peak_rss_mb"] - base["peak_rss_mb"]) / max(a["peak_rss_mb"]
                                                                  - base["peak_rss_mb"], 1.0)
        print(f"n x{b['n'] / a['n']:.0f}: time x{b['seconds'] / a['seconds']:.2f}, memory above "
              f"the baseline x{grow:.2f}")
    if args.json:
        print(json.dumps({"baseline": base, "rows": rows}))


if __name__ == "__main__":
    main()
