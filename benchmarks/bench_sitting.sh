#!/usr/bin/env bash
# Every figure of the speed page's targets (docs/speed/index.md) and the issues' old-versus-new
# comparisons, measured in one sitting, one benchmark after the other, each between two
# calibrations (`python -m timeit "sum(range(10**7))"`) with the load average and the UTC time,
# so that the page can state each figure once with the calibration beside it.
#   1. bench_alternate.sh OLD: bench_startup.py and bench_fmu_loop.py of both trees, three rounds,
#      then bench_trees.py (pinned pairs of the fused and generic steps);
#   2. bench_startup.py --floor and --modules: numba's floor, what a run imports;
#      bench_step.py: the fused Lb-KAN step and a warm `lbkan-fmu run`;
#   3. bench_init_search.py --screen 3: the three networks' searches, exact and screened, in pairs;
#   4. bench_reproduce.py --old OLD --pairs 1 --exact 1: `reproduce` of both trees, Table I compared;
#   5. bench_sweep.py --plan: planning a 10^6-point sweep;
#   6. bench_fmu_search.py: the search on the paper-plant FMU against the built-in plant.
# Instruction counts (callgrind: bench_rivals.py, bench_trees.py --callgrind 1) do not depend on the
# machine's load and are not part of a sitting.  pykan's figure needs pykan and torch installed.
# Usage: [PYTHON=python] benchmarks/bench_sitting.sh OLD_TREE > sitting.log 2>&1   (~30 min, 2 cores, nothing else running)
set -euo pipefail
old=$(cd "$1" && pwd)
here=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-python}
export PYTHONPATH="$here"
stamp() { echo "--- $(date -u +%H:%M:%S) UTC, load $(cut -d' ' -f1-3 /proc/loadavg), calibration: $($py -m timeit 'sum(range(10**7))')"; }
step() { echo; echo "=== $*"; stamp; }
cd "$here"
step "bench_alternate.sh $old"
PYTHONPATH= bash benchmarks/bench_alternate.sh "$old"
step "bench_startup.py --floor --reps 5 (what any run whose loop is numba's pays) and --modules --reps 3"
$py benchmarks/bench_startup.py --floor --reps 5
$py benchmarks/bench_startup.py --modules --reps 3
step "bench_step.py --reps 5"
$py benchmarks/bench_step.py --reps 5
step "bench_init_search.py --kinds lbkan,lbdnn,lblstm --screen 3 --seeds 1000000 --workers 2"
$py benchmarks/bench_init_search.py --kinds lbkan,lbdnn,lblstm --screen 3 --seeds 1000000 --workers 2
step "bench_reproduce.py --old $old --pairs 1 --exact 1"
$py benchmarks/bench_reproduce.py --old "$old" --pairs 1 --exact 1
step "bench_sweep.py --plan 1000000"
$py benchmarks/bench_sweep.py --plan 1000000
step "bench_fmu_search.py --workers 2 --candidates 1000"
$py benchmarks/bench_fmu_search.py --workers 2 --candidates 1000
stamp
