"""The second-order Lb-KAN closed-loop step against the first-order paper step, both in the fused loop.

Issue 27's figure: the filtered-error law (:mod:`lbkan_fmu.filtered_error`) on a two-joint
second-order plant (the built-in linear plant with ``order = 2``, x = [q; q̇], the KAN
``[4, 6, 4, 2]`` on ζ = [q; q̇], or ``[10, 6, 4, 2]`` on ζ with the reference) and on the two-link
arm of ``scenarios/arm.toml`` (its Lb-KAN ``[4, 6, 4, 2]``, the input map ``τ = B⁻¹ v`` of
``B = M̂(q_home)⁻¹`` inside the step: the must-show figure, target ≤ 1.7 × the paper step) against
the paper's Lb-KAN ``[4, 6, 4, 4]`` on the four-state plant — one step each of
:func:`cosim.loop.fused.fused_loop` (reference, controller, recorder, plant), and their ratio.

* default: µs per step, the median of ``--reps`` interleaved timings of ``--steps`` steps (wall time:
  on a loaded machine compare within one run);
* ``--callgrind 1``: instructions per step, which the machine's load does not change: the script
  runs itself under ``valgrind --tool=callgrind``, instrumented around 1000 and 3000 steps of each
  loop; the difference over 2000 steps cancels the set-up.

Another tree of the project runs with ``PYTHONPATH`` set to it (a tree without the second-order law
prints the paper step only, one without the arm in the fused loop no arm line).  Usage: ``python benchmarks/bench_step2.py [--reps 7] [--steps 20000]
[--callgrind 0]``
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

import callgrind      # (this folder: run as `python benchmarks/...`)
from options import options

from pathlib import Path

from cosim.config import scenario as sc
from cosim.loop.fused import fused_loop, fused_unfit, measure_params
from cosim.run.build import build_recorder, setup

try:        # a tree before the arm entered the fused loop: the loop without the input-map record
    from cosim.loop.fused_inputs import actuated_inputs, direct_inputs
except ImportError:
    actuated_inputs = direct_inputs = None

ARM = Path(__file__).resolve().parents[1] / "scenarios" / "arm.toml"

#: A two-joint mechanical plant q̈ = A21 q + A22 q̇ + τ (B = I: no input map, the fused loop).
TWO_JOINT = {"plant": {"kind": "linear", "order": 2,
                       "a": [[0, 0, 1, 0], [0, 0, 0, 1], [-2.0, 0.5, -0.4, 0.2], [0.3, -1.0, 0.0, -0.3]],
                       "b": [[0, 0], [0, 0], [1, 0], [0, 1]], "x0": [0.4, -0.3, 0.0, 0.2]},
             "reference": {"amplitude": [0.5, 0.5], "frequency": [1.0, 1.0]}}


def scenarios() -> dict:
    out = {"order 1: paper lbkan [4,6,4,4], four_state": sc.Scenario()}
    try:
        out["order 2: lbkan [4,6,4,2], zeta = [q; qdot]"] = sc.from_dict(TWO_JOINT)
        out["order 2: lbkan [10,6,4,2], zeta with reference"] = sc.from_dict(
            {**TWO_JOINT, "controller": {"network_input": "state+reference"}})
    except Exception as exc:        # a tree without the second-order law
        print(f"(no second-order law in this tree: {exc})")
    if direct_inputs is not None and ARM.is_file():
        out["order 2: lbkan on the arm (fused)"] = sc.load(ARM)
    return out


def job(scen, total: int = 200_000):
    """``run(n)``: n more steps of the scenario's fused loop (state carried on)."""
    scen = scen.replace(run__duration=total * scen.run.step, run__record_every=10)
    s = setup(scen, 0)
    rec = build_recorder(scen, s)
    why = fused_unfit(s.plant, s.controller, s.reference, [rec, *rec.companions])
    assert not why, why
    x = s.plant.reset(s.x0)
    s.controller.reset()
    inner = getattr(s.controller, "inner", s.controller)     # behind the arm's input map
    ctrl, ref, arrays = inner.kernel_arrays(), s.reference.kernel_params(), rec.kernel_arrays()
    meas, h, done = measure_params(None), float(scen.run.step), [0]
    extra = () if direct_inputs is None else (
        actuated_inputs(s.controller, rec.companions) if inner is not s.controller else direct_inputs(),)

    def run(n: int) -> None:
        k = done[0] if done[0] + n <= total else 0
        fused_loop(ctrl, x, 0.0, h, k, k + n, total, ref, s.plant.params, arrays, 0, 0, np.inf, meas, *extra)
        done[0] = k + n
    return run


def timed(reps: int, steps: int) -> None:
    runs = {name: job(scen) for name, scen in scenarios().items()}
    us = {name: [] for name in runs}
    for run in runs.values():
        run(10)
    for _ in range(reps):
        for name, run in runs.items():
            start = time.perf_counter()
            run(steps)
            us[name].append((time.perf_counter() - start) / steps * 1e6)
    med = {name: statistics.median(v) for name, v in us.items()}
    print(f"us per fused-loop step, median of {reps} interleaved timings of {steps} steps:")
    _table(med, "us")


def _table(values: dict, unit: str) -> None:
    first = next(iter(values.values()))
    for name, v in values.items():
        print(f"  {name:48s} {v:12,.3f} {unit}   x{v / first:.2f} of the paper step")


def _jobs() -> dict:
    return {name: job(scen) for name, scen in scenarios().items()}


def counted() -> None:
    counts = callgrind.count(__file__, _jobs())        # compiles outside valgrind, then counts in a child
    print(f"instructions per fused-loop step (callgrind, {callgrind.LARGE} steps minus {callgrind.SMALL}):")
    _table(counts, "instr")


def main() -> None:
    if "--child" in sys.argv:       # the run under callgrind (counted)
        callgrind.count_child(_jobs())
        return
    args = options(__doc__, reps=7, steps=20_000, callgrind=0)
    counted() if args.callgrind else timed(args.reps, args.steps)


if __name__ == "__main__":
    main()
