"""Speed of the Monte Carlo initialisation search (``lbkan-fmu init-search``) and of a full ``reproduce``.

Prints, after a warm-up that compiles the kernels or loads them from the JIT cache:

* µs per candidate-step of each evaluation path on one thread: the batched
  KAN kernel (``lbkan``) and the per-candidate fused loop (``lbdnn``,
  ``lblstm``; also ``lbkan`` through it, for scale);
* wall time of the full ``lbkan`` search, ``--candidates`` × ``--horizon`` s
  on ``--workers`` threads (median of ``--reps``; the issue's target is 60 s
  for 1000 × 60 s on two cores);
* wall time of a smaller ``lbdnn`` and ``lblstm`` search (``--small``
  candidates) and its extrapolation to the full size;
* an estimate of the default ``reproduce``: the three full searches plus
  ``compare`` of 20 runs × 3 networks × 100 s, the latter measured (into a
  temporary folder) unless ``--no-compare``.

Usage: ``python benchmarks/bench_init_search.py [--reps 3] [--workers 2] [--candidates 1000]
[--horizon 60] [--small 64] [--no-compare]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from cosim.config import scenario as sc
from cosim.loop.search_lanes import serial_costs
from cosim.studies.init_search import draw_candidates, evaluate, search, search_problem

KINDS = ("lbkan", "lbdnn", "lblstm")


def us_per_candidate_step(scen, kind: str, n: int, horizon: float, serial: bool = False) -> float:
    """One thread: ``n`` candidates × ``horizon`` s; ``serial`` forces the per-candidate loop for the KAN."""
    problem = search_problem(scen, kind, horizon, 10**6)
    thetas = draw_candidates(scen, kind, n, 10**6)
    start = time.perf_counter()
    if serial:
        serial_costs(thetas, problem)
    else:
        evaluate(problem, thetas, workers=1)
    return (time.perf_counter() - start) / (n * problem.n_steps) * 1e6


def search_wall(scen, kind: str, n: int, horizon: float, workers: int, reps: int) -> list[float]:
    out = []
    for _ in range(reps):
        out.append(search(scen, kind, n, horizon, workers=workers).wall_s)
    return out


def compare_wall(workers: int) -> float:
    from cosim.studies.compare import compare

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        compare(sc.Scenario(), list(KINDS), 20, 0, workers, Path(tmp))
        return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--horizon", type=float, default=60.0)
    ap.add_argument("--small", type=int, default=64, help="candidates of the lbdnn / lblstm searches")
    ap.add_argument("--no-compare", action="store_true", help="estimate compare instead of running it")
    args = ap.parse_args()
    scen = sc.Scenario()
    for kind in KINDS:                                      # compile or load the JIT cache
        search(scen, kind, 2, 0.01)
    print(f"machine: {os.cpu_count()} CPUs; workers {args.workers}")
    print("one thread, 64 candidates x 20 s:")
    for kind, serial in (("lbkan", False), ("lbkan", True), ("lbdnn", False), ("lblstm", False)):
        us = us_per_candidate_step(scen, kind, 64, 20.0, serial)
        path = "per-candidate fused loop" if serial or kind != "lbkan" else "batched kernel"
        print(f"  {kind:7s} {path:25s} {us:.3f} us per candidate-step")
    steps = args.candidates * round(args.horizon / scen.run.step)
    walls = search_wall(scen, "lbkan", args.candidates, args.horizon, args.workers, args.reps)
    kan = statistics.median(walls)
    print(f"lbkan  search {args.candidates} x {args.horizon:g} s, {args.workers} workers: {kan:.1f} s "
          f"(median of {len(walls)}: {', '.join(f'{w:.1f}' for w in walls)}; {kan / steps * 1e6:.3f} us "
          f"per candidate-step)")
    full = {"lbkan": kan}
    for kind in ("lbdnn", "lblstm"):
        walls = search_wall(scen, kind, args.small, args.horizon, args.workers, max(1, args.reps // 2))
        w = statistics.median(walls)
        full[kind] = w * args.candidates / args.small
        print(f"{kind} search {args.small} x {args.horizon:g} s, {args.workers} workers: {w:.1f} s "
              f"-> {args.candidates} candidates ~ {full[kind]:.0f} s")
    if args.no_compare:
        cmp_s = 20 * 3 * 100_000 * 2.5e-6 / args.workers
        how = "estimated at 2.5 us/step"
    else:
        cmp_s = compare_wall(args.workers)
        how = "measured"
    total = sum(full.values()) + cmp_s
    print(f"compare 20 runs x 3 networks x 100 s: {cmp_s:.1f} s ({how})")
    print(f"reproduce estimate (3 searches + compare): {total:.0f} s (target 300 s)")


if __name__ == "__main__":
    main()
