"""Each linear rival's closed-loop step as a ratio to the fused Lb-KAN step, in one run.

The paper scenario (built-in plant, h = 1e-3) with each controller through the fused compiled loop
(``lbkan-fmu run``'s path): per round, every kind runs ``--steps`` steps once, interleaved, and its
µs per step (the summary's ``wall_s`` / ``steps``, compile time excluded) is divided by Lb-KAN's of
the same round; the median ratio over ``--reps`` rounds is printed (target ≤ 0.6 for the linear
rivals).  Wall time: on a busy machine only the ratios within one run mean anything.

Usage: ``python benchmarks/bench_rivals.py [--reps 7] [--steps 50000] [--kinds lqr,lqi,pid,place,gain_scheduled]``
"""

from __future__ import annotations

import argparse
import statistics

from cosim.config import scenario as sc
from cosim.run.runner import execute

BASE = "lbkan"


def per_step_us(scen, kind: str) -> float:
    summary, *_ = execute(scen.replace(controller__kind=kind), 0)
    assert summary["loop"] == "fused", (kind, summary["loop_reason"])
    return summary["wall_s"] / summary["steps"] * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--kinds", default="lqr,lqi,pid,place,gain_scheduled")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    scen = sc.Scenario().replace(run__duration=args.steps * 1e-3)
    for kind in [BASE, *kinds]:             # warm-up: compile or load every loop
        per_step_us(scen.replace(run__duration=0.01), kind)
    us = {k: [] for k in [BASE, *kinds]}
    for _ in range(args.reps):
        for kind in [BASE, *kinds]:
            us[kind].append(per_step_us(scen, kind))
    base = statistics.median(us[BASE])
    print(f"{BASE:>15}: {base:.3f} us/step (median of {args.reps} rounds of {args.steps} steps)")
    for kind in kinds:
        ratios = [a / b for a, b in zip(us[kind], us[BASE])]
        print(f"{kind:>15}: {statistics.median(us[kind]):.3f} us/step, ratio to {BASE} "
              f"{statistics.median(ratios):.3f} (median per round)")


if __name__ == "__main__":
    main()
