#!/usr/bin/env bash
# Two trees of the project alternated in one sitting (issue 30's "old versus new"):
# bench_startup.py and bench_fmu_loop.py, three rounds, old then new, each with PYTHONPATH set to
# its tree and a numba cache of its own; then bench_trees.py (pinned pairs); the calibration first
# and last.  With CALLGRIND=1 also the instruction counts, which the machine's load does not change
# (valgrind; ~30 min): bench_trees.py --callgrind 1 (fused and generic step) and
# bench_fmu_loop.py --callgrind 1 (the compiled FMU loop), both trees in each.
# Usage: [CALLGRIND=1] benchmarks/bench_alternate.sh OLD_TREE [NEW_TREE]   (NEW_TREE: this one)
set -euo pipefail
old=$(cd "$1" && pwd)
new=$(cd "${2:-$(dirname "$0")/..}" && pwd)
py=${PYTHON:-python}
cal() { echo "calibration: $($py -m timeit 'sum(range(10**7))')"; }
cal
for round in 1 2 3; do
  for bench in bench_startup.py bench_fmu_loop.py; do
    for tree in "$old" "$new"; do
      echo "=== round $round  $tree  $bench"
      (cd "$tree" && PYTHONPATH="$tree" LBKAN_FMU_CACHE_DIR="${TMPDIR:-/tmp}/bench-alt-$(basename "$tree")" \
        $py "benchmarks/$bench" --reps 5)
    done
  done
done
echo "=== bench_trees (pinned pairs)"
(cd "$new" && PYTHONPATH="$new" $py benchmarks/bench_trees.py --other "$old")
cal
if [ "${CALLGRIND:-0}" = 1 ]; then
  echo "=== instructions per step (callgrind)"
  (cd "$new" && PYTHONPATH="$new" $py benchmarks/bench_trees.py --other "$old" --callgrind 1)
  (cd "$new" && PYTHONPATH="$new" $py benchmarks/bench_fmu_loop.py --other "$old" --callgrind 1)
fi
