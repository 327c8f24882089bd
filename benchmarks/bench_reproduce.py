"""The reproduction: ``metriplectic reproduce`` against the plain SciPy + matplotlib script.

    python benchmarks/bench_reproduce.py [--repeat 1]

Wall time of whole processes, side by side in this run: ``baseline_reproduce.py`` (the six
runs with DOP853 at rtol = atol = 1e-13 and the twelve figures in PNG and SVG), then
``metriplectic reproduce --out DIR --no-cycle`` (the same work: six runs, twelve figures in
PNG and SVG, plus summary.json, report.md and the saved runs) first with an empty
compiled-program cache and then with the cache filled, and the full default command (with the
canonical-variable cycle figures, which the plain script does not draw). The final states of
both are compared.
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

import numpy as np

HERE = Path(__file__).resolve().parent


def wall(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=env)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    py = sys.executable
    cli = [py, "-m", "metriplectic.cli", "reproduce"]
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "METRIPLECTIC_CACHE_DIR": os.path.join(tmp, "cache")}
        rows = []
        for r in range(args.repeat):
            base = wall([py, str(HERE / "baseline_reproduce.py"), f"{tmp}/b{r}"], env)
            cold = wall(cli + ["--out", f"{tmp}/c{r}", "--no-cycle"], env) if r == 0 else None
            warm = wall(cli + ["--out", f"{tmp}/w{r}", "--no-cycle"], env)
            full = wall(cli + ["--out", f"{tmp}/f{r}"], env)
            rows.append((base, cold, warm, full))
        b = json.loads(Path(f"{tmp}/b0/summary.json").read_text())["runs"]
        m = json.loads(Path(f"{tmp}/w0/summary.json").read_text())["runs"]
    base = min(r[0] for r in rows)
    cold = rows[0][1]
    warm = min(r[2] for r in rows)
    full = min(r[3] for r in rows)
    print(f"plain SciPy + matplotlib script:           {base:7.2f} s")
    print(f"metriplectic reproduce --no-cycle (cold):  {cold:7.2f} s  ratio {cold / base:.2f}")
    print(f"metriplectic reproduce --no-cycle (warm):  {warm:7.2f} s  ratio {warm / base:.2f}")
    print(f"metriplectic reproduce (with the cycle):   {full:7.2f} s  ratio {full / base:.2f}")
    diff = max(np.abs(np.asarray(x["L_final"]) - np.asarray(y["L_final"])).max()
               for x, y in zip(b, m))
    print(f"largest difference of the final states, script vs metriplectic: {diff:.1e} (each "
          "stops at its own first point within 1e-6 rad, so they differ by about that angle)")
    print("ratio = metriplectic wall / plain script wall (same run; <= 1 meets the target)")


if __name__ == "__main__":
    main()
