"""Per-step cost of every controller, and how ``compare`` scales with workers.

Prints (median of several repetitions, after a warm-up):

* µs per closed-loop step on the built-in plant for lbkan, lbdnn, lblstm
  (the fused compiled loop) and lqr (the generic loop: it has no compiled
  kernel), with each as a ratio to lbkan;
* the wall time of one ``compare`` batch with 1 and with 2 workers, and the
  ratio (on a quiet 2-core machine it should approach 2).

Usage: ``python benchmarks/bench_compare.py [--reps 5] [--runs 4] [--duration 20]``
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

from cosim.config import scenario as sc
from cosim.studies.compare import compare
from cosim.run.runner import execute
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)

KINDS = ("lbkan", "lbdnn", "lblstm", "lqr")


def per_step_us(kind: str, reps: int, steps: int = 50_000) -> float:
    scen = sc.Scenario().replace(run__duration=steps * 1e-3)
    execute(scen.replace(run__duration=0.01), 0, kind=kind)
    return statistics.median(execute(scen, 0, kind=kind)[0]["wall_s"] / steps * 1e6 for _ in range(reps))


def compare_wall_s(workers: int, runs: int, duration: float, reps: int) -> float:
    scen = sc.Scenario().replace(run__duration=duration)
    times = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as tmp:
            times.append(compare(scen, list(KINDS), runs, 0, workers, Path(tmp)).wall_s)
    return statistics.median(times)


def main() -> None:
    args = options(__doc__, reps=5, runs=4, duration=20.0)
    us = {k: per_step_us(k, args.reps) for k in KINDS}
    for k in KINDS:
        path = "generic loop" if k == "lqr" else "fused loop"
        print(f"{k:7s} {us[k]:7.3f} us/step  ({us[k] / us['lbkan']:.2f} x lbkan, {path}; median of {args.reps})")
    one = compare_wall_s(1, args.runs, args.duration, max(1, args.reps // 2))
    two = compare_wall_s(2, args.runs, args.duration, max(1, args.reps // 2))
    print(f"compare {args.runs} runs x {len(KINDS)} controllers x {args.duration:g} s: "
          f"1 worker {one:.2f} s, 2 workers {two:.2f} s, ratio {one / two:.2f}")


if __name__ == "__main__":
    main()
