"""Throughput, parent memory and scaling of ``sweep`` on the local process pool.

Prints:

* runs/s of a 10 000-run Lb-KAN sweep of 0.01-s runs with ``keep = "summary"``
  on 2 workers (the issue asks ≥ 500 runs/s: runs are grouped per worker task,
  not one fork each);
* the parent's resident memory after the first 100 and after all runs of a
  1 000-run sweep of 5-s runs (``keep = "all"``), and the growth in % (< 10 %);
* the wall time of a sweep of 20-s runs with 1 and 2 workers and the speed-up
  (≥ 1.8 on a quiet 2-core machine).

* with ``--plan N`` (and nothing else): the planner's cost in µs per point of an N-point sweep
  (Γ × k_e × step, each of about N^(1/3) values, one seed; median of ``--repeat`` plans; the issue asks
  ≤ 20 µs per point).

Usage: ``python benchmarks/bench_sweep.py [--short 10000] [--memory 1000] [--scaling 200]``,
``python benchmarks/bench_sweep.py --plan 1000000 [--repeat 5]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from cosim.config import scenario as sc
from cosim.studies.sweep import Options, sweep


def rss_mib() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def throughput(n: int, root: Path) -> float:
    scen = sc.Scenario().replace(run__duration=0.01, run__steady_from=0.005)
    start = time.perf_counter()
    res = sweep(scen, {}, "product", ["lbkan"], list(range(n)), root / "short", Options(workers=2, keep="summary"))
    wall = time.perf_counter() - start
    assert len(res.rows) == n and not res.failed
    return n / wall


def memory(n: int, root: Path) -> tuple[float, float]:
    scen = sc.Scenario().replace(run__duration=5.0, run__steady_from=2.5)
    marks = {}

    def progress(done, failed, running, total):
        if done >= 100 and "first" not in marks:
            marks["first"] = rss_mib()
        marks["last"] = rss_mib()

    res = sweep(scen, {}, "product", ["lbkan"], list(range(n)), root / "memory", Options(workers=2), progress)
    assert len(res.rows) == n
    return marks["first"], marks["last"]


def scaling(n: int, root: Path) -> tuple[float, float]:
    scen = sc.Scenario().replace(run__duration=20.0)
    walls = []
    for workers in (1, 2):
        start = time.perf_counter()
        sweep(scen, {}, "product", ["lbkan"], list(range(n)), root / f"scale{workers}",
              Options(workers=workers, keep="summary"))
        walls.append(time.perf_counter() - start)
    return walls[0], walls[1]


def planning(n: int, repeat: int) -> tuple[int, list]:
    """µs per point of :func:`cosim.config.sweep_plan.plan` of an ``n``-point sweep, ``repeat`` times."""
    from cosim.config.sweep_plan import plan

    side = round(n ** (1 / 3))
    axes = {"controller.lbkan.gamma": [1.0 + 0.01 * i for i in range(side)],
            "controller.k_e": [1.0 + 0.01 * i for i in range(side)],
            "run.step": [0.001 * (1 + 0.001 * i) for i in range(n // side // side)]}
    base = sc.Scenario()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        specs = plan(base, axes, "product", ["lbkan"], [0], max_runs=None)
        times.append((time.perf_counter() - start) / len(specs) * 1e6)
        del specs
    return side * side * (n // side // side), times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", type=int, default=10_000, help="runs of 0.01 s (default 10000)")
    ap.add_argument("--memory", type=int, default=1_000, help="runs of 5 s (default 1000)")
    ap.add_argument("--scaling", type=int, default=200, help="runs of 20 s per worker count (default 200)")
    ap.add_argument("--plan", type=int, metavar="N", help="only the planner: µs per point of an N-point sweep")
    ap.add_argument("--repeat", type=int, default=5, help="plans measured with --plan (default 5)")
    args = ap.parse_args()
    if args.plan:
        import statistics

        points, times = planning(args.plan, args.repeat)
        med = statistics.median(times)
        print(f"planning a sweep of {points:,} points (3 axes, 1 seed): {med:.1f} µs per point, median of "
              f"{len(times)} ({', '.join(f'{t:.1f}' for t in times)}); {'ok' if med <= 20 else 'ABOVE'} the 20 "
              f"µs asked")
        return
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        root = Path(tmp)
        rate = throughput(args.short, root)
        print(f"{args.short} Lb-KAN runs of 0.01 s, keep summary, 2 workers: {rate:,.0f} runs/s "
              f"({'ok' if rate >= 500 else 'BELOW'} the 500 runs/s asked)")
        first, last = memory(args.memory, root)
        growth = 100.0 * (last - first) / first
        print(f"{args.memory} runs of 5 s, 2 workers: parent RSS {first:.1f} MiB after 100 runs, {last:.1f} MiB "
              f"after {args.memory}: {growth:+.1f} % ({'ok' if growth < 10 else 'ABOVE'} the 10 % allowed)")
        one, two = scaling(args.scaling, root)
        print(f"{args.scaling} runs of 20 s: 1 worker {one:.1f} s, 2 workers {two:.1f} s, speed-up {one / two:.2f} "
              f"({'ok' if one / two >= 1.8 else 'BELOW'} the 1.8 asked)")


if __name__ == "__main__":
    main()
