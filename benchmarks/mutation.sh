#!/usr/bin/env bash
# Mutation testing of the physics modules with mutmut (>= 3), one module at a time.
#
#   benchmarks/mutation.sh                 # every module, in the order below
#   benchmarks/mutation.sh system brackets # only these
#   benchmarks/mutation.sh --tally         # only print the table of what has been run so far
#   benchmarks/mutation.sh --check NAME tests/test_x.py   # one mutant against the current tests
#   benchmarks/mutation.sh --sample 25 checks zoo   # 25 mutants of each, drawn at random (seed 0)
#
# Not part of CI or of the test suite: it runs the selected test files once per mutant and takes
# hours for the whole list on two cores. Configuration (files to mutate, test files, forkserver
# isolation) is in pyproject.toml [tool.mutmut]; mutmut's work directory is mutants/ (ignored by
# git), where results persist, so an interrupted run resumes where it stopped.
#
# JAX: each mutant runs in a fresh interpreter (process_isolation = "spawn"); a forked child of a
# process that has initialised JAX deadlocks (tried: fork and forkserver time out every mutant),
# and would also reuse programs compiled from the unmutated code. XLA is
# kept on the CPU and single-threaded, so one child uses one core.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-/work/main/.venv/bin/python}
MUTMUT=${MUTMUT:-"$(dirname "$PY")/mutmut"}
export JAX_PLATFORMS=cpu
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
unset PYTHONPATH  # mutmut imports the mutated copy under mutants/src, never src/

MODULES=(system brackets operators checks probes
         integrators.methods integrators.discrete_gradient integrators.dg_solver
         zoo landau.kernel landau.entropy landau.system)

tally() {
    "$PY" - "$@" <<'PYEOF'
import json, pathlib, sys
from collections import Counter
status = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped",
          36: "timeout", 24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout",
          37: "killed", None: "not run"}
root = pathlib.Path("mutants/src")
rows = []
for mod in sys.argv[1:]:
    counts = Counter()
    for meta in sorted(root.glob("metriplectic/**/*.py.meta")):
        for key, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            name = key.split(".x_")[0].split(".xǁ")[0]
            if name == f"metriplectic.{mod}" or name.startswith(f"metriplectic.{mod}."):
                counts[status.get(code, "suspicious")] += 1
    rows.append((mod, counts))
print(f"{'module':32s} {'killed':>7s} {'total':>6s} {'score':>6s} {'survived':>8s} "
      f"{'timeout':>7s} {'no tests':>8s} {'suspicious':>10s} {'not run':>7s}")
for mod, c in rows:
    total = sum(c.values())
    ran = total - c["not run"]
    score = f"{100 * c['killed'] / ran:.1f}%" if ran else "-"
    print(f"{mod:32s} {c['killed']:7d} {total:6d} {score:>6s} {c['survived']:8d} "
          f"{c['timeout']:7d} {c['no tests']:8d} {c['suspicious']:10d} {c['not run']:7d}")
PYEOF
}

if [[ "${1:-}" == "--check" ]]; then
    # benchmarks/mutation.sh --check MUTANT_NAME tests/test_x.py ...: run the current test files
    # against one mutant of the mutants/ tree (after tests were added, without a new mutmut run)
    name=$2
    shift 2
    if MUTANT_UNDER_TEST="$name" PYTHONPATH="$PWD/mutants/src" nice -n 15 "$PY" -m pytest -x -q \
        -p no:cacheprovider "$@" > /dev/null 2>&1; then
        echo "survived $name"
    else
        echo "killed   $name"
    fi
    exit 0
fi

if [[ "${1:-}" == "--tally" ]]; then
    shift
    tally "${@:-${MODULES[@]}}"
    exit 0
fi

if [[ "${1:-}" == "--sample" ]]; then
    # benchmarks/mutation.sh --sample K MODULE...: K mutants of each module drawn at random
    # (seed 0, so a rerun draws the same ones and resumes), for modules whose thousands of
    # mutants take longer than a session: the score is then killed / run
    k=$2
    shift 2
    # mutmut writes the mutants (the .meta files) on its first run; generate them if missing
    [[ -d mutants/src ]] || "$MUTMUT" run "metriplectic.none.*" > /dev/null 2>&1 || true
    for mod in "${@:-${MODULES[@]}}"; do
        echo "== metriplectic.$mod: $k mutants drawn"
        mapfile -t names < <("$PY" - "$mod" "$k" <<'PYEOF'
import json, pathlib, random, sys
mod, k = sys.argv[1], int(sys.argv[2])
keys = sorted(key for meta in pathlib.Path("mutants/src").glob("metriplectic/**/*.py.meta")
              for key in json.loads(meta.read_text())["exit_code_by_key"]
              if (name := key.split(".x_")[0].split(".xǁ")[0]) == f"metriplectic.{mod}"
              or name.startswith(f"metriplectic.{mod}."))
done = {key for meta in pathlib.Path("mutants/src").glob("metriplectic/**/*.py.meta")
        for key, code in json.loads(meta.read_text())["exit_code_by_key"].items()
        if code is not None}
# the first K of one seeded permutation: a larger K adds mutants to a smaller one's; those
# with a result already are not run again (the tally counts every mutant with a result)
drawn = random.Random(0).sample(keys, len(keys))[:k]
print("\n".join(key for key in drawn if key not in done))
PYEOF
)
        if (( ${#names[@]} )); then
            nice -n 15 "$MUTMUT" run --max-children 1 "${names[@]}" > "mutants/run-$mod.log" 2>&1 || true
            tail -n 3 "mutants/run-$mod.log"
        fi
    done
    tally "${@:-${MODULES[@]}}"
    exit 0
fi

selected=("${@:-${MODULES[@]}}")
for mod in "${selected[@]}"; do
    echo "== metriplectic.$mod"
    nice -n 15 "$MUTMUT" run --max-children 1 "metriplectic.$mod.*" | tail -n 3 || true
done
tally "${selected[@]}"
