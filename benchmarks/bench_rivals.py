"""Each rival's closed-loop step as a ratio to the fused Lb-KAN step, in one run.

The paper scenario (built-in plant, h = 1e-3) with each controller through the fused compiled loop
(``lbkan-fmu run``'s path; a closed-loop step is the reference, the controller, the plant's RK4 step
and the record):

* default: per round, every kind runs ``--steps`` steps once, interleaved, and its µs per step (the
  summary's ``wall_s`` / ``steps``, compile time excluded) is divided by Lb-KAN's of the same round;
  the median ratio over ``--reps`` rounds is printed.  Wall time: on a busy machine only the ratios
  within one run mean anything.
* ``--callgrind 1``: instructions per closed-loop step, which the machine's load does not change
  (:mod:`callgrind`: 2000 steps and 12 000 more of each kind's fused loop, set up once outside the
  count, the difference over 10 000 steps per step), and each kind's ratio to Lb-KAN's against its target
  (≤ 0.6 for the linear rivals, ≤ 0.8 for MRAC; issue 26).  With ``--old DIR`` (another tree of the
  project, e.g. a ``git worktree`` of an older commit) Lb-KAN's count is also taken with
  ``PYTHONPATH=DIR`` and ``LBKAN_FMU_CACHE_DIR`` set to ``--old-cache``, and the two compared.

Usage: ``python benchmarks/bench_rivals.py [--reps 7] [--steps 50000] [--kinds lqr,lqi,pid,place,gain_scheduled,hinf,mrac]
[--callgrind 0] [--old DIR] [--old-cache DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import callgrind
from bench_step2 import job

from cosim.config import scenario as sc
from cosim.run.runner import execute

BASE = "lbkan"
KINDS = "lqr,lqi,pid,place,gain_scheduled,hinf,mrac"
#: The targets of issue 26, as the ratio of a kind's step to Lb-KAN's (the linear rivals': 0.6).
TARGET = {"mrac": 0.8}
LINEAR_TARGET = 0.6
#: Steps of the two counted runs (the difference is divided).
SMALL, LARGE = 2000, 12_000


def run_steps(kind: str, n: int):
    """``n`` steps of the paper scenario under ``kind`` (the fused loop, asserted)."""
    summary, *_ = execute(sc.Scenario().replace(controller__kind=kind, run__duration=n * 1e-3), 0)
    assert summary["loop"] == "fused", (kind, summary.get("loop_reason"))
    assert summary["steps"] == n, (kind, summary["steps"], n)
    return summary


def per_step_us(kind: str, n: int) -> float:
    summary = run_steps(kind, n)
    return summary["wall_s"] / summary["steps"] * 1e6


def jobs(kinds) -> dict:
    """``{kind: run(n)}``: ``n`` more steps of each kind's fused loop (:func:`bench_step2.job`), set up once.

    The design (H∞'s takes seconds) and the run's set-up stay out of the counted calls: counted in
    each, their variation from run to run would not cancel in the difference of two runs."""
    return {kind: job(sc.Scenario().replace(controller__kind=kind)) for kind in kinds}


def timed(kinds, reps: int, steps: int) -> None:
    for kind in [BASE, *kinds]:             # warm-up: compile or load every loop
        per_step_us(kind, 10)
    us = {k: [] for k in [BASE, *kinds]}
    for _ in range(reps):
        for kind in [BASE, *kinds]:
            us[kind].append(per_step_us(kind, steps))
    base = statistics.median(us[BASE])
    print(f"{BASE:>15}: {base:.3f} us/step (median of {reps} rounds of {steps} steps)")
    for kind in kinds:
        ratios = [a / b for a, b in zip(us[kind], us[BASE])]
        print(f"{kind:>15}: {statistics.median(us[kind]):.3f} us/step, ratio to {BASE} "
              f"{statistics.median(ratios):.3f} (median per round)")


def old_count(old: str, cache: str) -> float:
    """Lb-KAN's instructions per step in the tree ``old`` (this script, run with ``PYTHONPATH=old``)."""
    with tempfile.TemporaryDirectory(prefix="bench_rivals_old_") as tmp:
        out = Path(tmp) / "counts.json"
        env = {**os.environ, "PYTHONPATH": old, "LBKAN_FMU_CACHE_DIR": cache}
        p = subprocess.run([sys.executable, __file__, "--callgrind", "1", "--kinds", "", "--json", str(out)],
                           cwd=old, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if p.returncode:
            sys.exit(f"bench_rivals: the count in {old} failed (exit {p.returncode}): {p.stderr[-300:]}")
        return json.loads(out.read_text())[BASE]


def counted(kinds, json_out: str | None, old: str | None, old_cache: str) -> None:
    counts = callgrind.count(__file__, jobs([BASE, *kinds]), ["--kinds", ",".join(kinds)], SMALL, LARGE)
    if json_out:
        Path(json_out).write_text(json.dumps(counts))
        return
    base = counts[BASE]
    print(f"instructions per closed-loop step (callgrind, {LARGE} steps minus {SMALL}, over {LARGE - SMALL}; "
          "paper scenario, fused loop):")
    print(f"  {BASE:15s} {base:9,.0f}")
    for kind in kinds:
        target = TARGET.get(kind, LINEAR_TARGET)
        ratio = counts[kind] / base
        print(f"  {kind:15s} {counts[kind]:9,.0f}  ratio {ratio:.3f}  target <= {target}  "
              f"{'met' if ratio <= target else 'NOT met'}")
    if old:
        before = old_count(old, old_cache)
        print(f"  {BASE} in {old}: {before:,.0f}; now / then = {base / before:.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--kinds", default=KINDS)
    ap.add_argument("--callgrind", type=int, default=0)
    ap.add_argument("--old", default=None)
    ap.add_argument("--old-cache", default=os.path.join(tempfile.gettempdir(), "bench_rivals_old_cache"))
    ap.add_argument("--json", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    if args.child:
        callgrind.count_child(jobs([BASE, *kinds]), SMALL, LARGE)
    elif args.callgrind:
        counted(kinds, args.json, args.old, args.old_cache)
    else:
        timed(kinds, args.reps, args.steps)


if __name__ == "__main__":
    main()
