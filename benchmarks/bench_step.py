"""Per-step cost of the Lb-KAN closed loop with the built-in plant, and a full paper run.

Prints the median of several repetitions (after a warm-up that compiles or
loads the JIT cache):

* µs per closed-loop step through the fused compiled loop (``lbkan-fmu run``'s
  path for the built-in plant);
* µs per step through the generic Python master (the path FMU plants take),
  for scale;
* wall time of ``lbkan-fmu run`` of the full 100-s paper scenario as a user
  runs it, a fresh process each time (imports, JIT cache load, writing files):
  :func:`bench_startup.cli_wall_s`, whose script also splits it (children with
  Python's bytecode cache, as a warm installation has it).

Usage: ``python benchmarks/bench_step.py [--reps 5] [--steps 100000]``
"""

from __future__ import annotations

import argparse
import statistics

from bench_startup import cli_wall_s          # (this folder: the scripts run as `python benchmarks/...`)
from cosim.config import scenario as sc
from cosim.run.runner import execute


def per_step_us(steps: int, fast: bool, reps: int) -> float:
    scen = sc.Scenario().replace(run__duration=steps * 1e-3)
    execute(scen.replace(run__duration=0.01), 0, fast=fast)        # warm-up / compile
    times = []
    for _ in range(reps):
        summary, *_ = execute(scen, 0, fast=fast)
        times.append(summary["wall_s"] / summary["steps"] * 1e6)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--steps", type=int, default=100_000)
    args = ap.parse_args()
    fused = per_step_us(args.steps, True, args.reps)
    generic = per_step_us(min(args.steps, 20_000), False, args.reps)
    print(f"lbkan + four_state, fused loop : {fused:.3f} us/step (median of {args.reps})")
    print(f"lbkan + four_state, generic    : {generic:.3f} us/step (median of {args.reps})")
    print(f"generic / fused                : {generic / fused:.1f}")
    print(f"lbkan-fmu run, 100 s paper run : {cli_wall_s(args.reps):.3f} s wall (median of {args.reps}, warm cache)")
    # Issue 27: the second-order law's step against the paper's (bench_step2.py; --callgrind 1 there counts).
    from bench_step2 import timed as order2_timed

    order2_timed(args.reps, min(args.steps, 20_000))


if __name__ == "__main__":
    main()
