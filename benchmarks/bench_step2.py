"""The second-order Lb-KAN closed-loop step against the first-order paper step, both in the fused loop.

Issue 27's figure: the filtered-error law (:mod:`lbkan_fmu.filtered_error`) on a two-joint
second-order plant (the built-in linear plant with ``order = 2``, x = [q; q̇], the KAN
``[4, 6, 4, 2]`` on ζ = [q; q̇], or ``[10, 6, 4, 2]`` on ζ with the reference) against the paper's
Lb-KAN ``[4, 6, 4, 4]`` on the four-state plant — one step each of :func:`cosim.loop.fused.fused_loop`
(reference, controller, recorder, plant), and their ratio.

* default: µs per step, the median of ``--reps`` interleaved timings of ``--steps`` steps (wall time:
  on a loaded machine compare within one run);
* ``--callgrind 1``: instructions per step, which the machine's load does not change: the script
  runs itself under ``valgrind --tool=callgrind``, instrumented around 1000 and 3000 steps of each
  loop; the difference over 2000 steps cancels the set-up.

Another tree of the project runs with ``PYTHONPATH`` set to it (a tree without the second-order law
prints the paper step only).  Usage: ``python benchmarks/bench_step2.py [--reps 7] [--steps 20000]
[--callgrind 0]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.loop.fused import fused_loop, measure_params
from cosim.run.build import build_recorder, setup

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
    return out


def job(scen, total: int = 200_000):
    """``run(n)``: n more steps of the scenario's fused loop (state carried on)."""
    scen = scen.replace(run__duration=total * scen.run.step, run__record_every=10)
    s = setup(scen, 0)
    rec = build_recorder(scen, s)
    x = s.plant.reset(s.x0)
    s.controller.reset()
    ctrl, ref, arrays = s.controller.kernel_arrays(), s.reference.kernel_params(), rec.kernel_arrays()
    meas, h, done = measure_params(None), float(scen.run.step), [0]

    def run(n: int) -> None:
        k = done[0] if done[0] + n <= total else 0
        fused_loop(ctrl, x, 0.0, h, k, k + n, total, ref, s.plant.params, arrays, 0, 0, np.inf, meas)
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


def counted_child() -> None:
    runs = list(job(scen) for scen in scenarios().values())
    pid = str(os.getpid())
    ctl = lambda *a: subprocess.run(["callgrind_control", *a, pid], check=True, capture_output=True)
    for i, run in enumerate(runs):
        run(10)
        for n in (1000, 3000):
            ctl("-z")
            ctl("-i", "on")
            run(n)
            ctl("-i", "off")
            ctl("-d", f"job{i}:{n}")


def counted() -> None:
    if not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        sys.exit("bench_step2: --callgrind 1 needs valgrind and callgrind_control on PATH")
    names = list(scenarios())
    for scen in scenarios().values():          # compile (into the cache) outside valgrind
        job(scen)(10)
    with tempfile.TemporaryDirectory(prefix="bench_step2_") as tmp:
        out = Path(tmp) / "cg.out"
        p = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}",
                            sys.executable, __file__, "--child"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
        if p.returncode:
            sys.exit(f"bench_step2: the callgrind run failed (exit {p.returncode}): {p.stderr[-300:]}")
        totals = {}
        for part in Path(tmp).glob("cg.out.*"):
            text = part.read_text()
            trigger = next(line for line in text.splitlines() if line.startswith("desc: Trigger:")).split()[-1]
            totals[trigger] = int(next(line for line in text.splitlines() if line.startswith("totals:")).split()[1])
    print("instructions per fused-loop step (callgrind, 3000 steps minus 1000, over 2000):")
    _table({name: (totals[f"job{i}:3000"] - totals[f"job{i}:1000"]) / 2000 for i, name in enumerate(names)}, "instr")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--callgrind", type=int, default=0)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        counted_child()
    elif args.callgrind:
        counted()
    else:
        timed(args.reps, args.steps)


if __name__ == "__main__":
    main()
