"""Cost of an SSP system plant: the two-FMU split plant (actuator_fmi2 ahead of four_state_fmi2, CS, FMI 2.0)
in the Lb-KAN closed loop, next to the sum of its parts' steps, measured side by side in one run.

scenarios/ssp_actuator.toml (Lb-KAN [4, 6, 4, 4], the paper's sinusoid, the Recorder), ``--steps`` steps.
Prints medians of ``--reps`` repetitions (interleaved, after a warm-up), µs per step:

Compiled (issue 28's target: (a) <= 1.3 × (b + c + d)):

* (a) ``closed loop``: :func:`cosim.loop.fmu_fast.try_fmu_compiled` on the
  :class:`plants.ssp.system.SSPPlant` (Gauss–Seidel), the loop the runner takes;
* (b) ``actuator alone``: a compiled loop of the actuator's step as the system makes it
  (``set`` u, ``doStep``, ``get`` tau), through its C function pointers;
* (c) ``plant alone``: the same for the four-state FMU (``set`` u, ``doStep``, ``get`` x, ``get`` f);
* (d) ``controller alone``: the reference and the Lyapunov step, compiled, no plant
  (``benchmarks/bench_fmu_loop.py``'s kernels);

and, for scale, the generic master on the same objects (:func:`cosim.loop.master.simulate`), against
the Python steps of its parts (``FMUPlant.step`` of each component, ``LbKANController.step``).

``--callgrind 1``: instructions per step of (a)–(d) instead, which the machine's load does not
change (``benchmarks/callgrind.py``: 3000 steps minus 1000 of each, under valgrind).

Usage: ``PYTHONPATH=. python benchmarks/bench_ssp.py [--reps 5] [--steps 20000] [--callgrind 0]``
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.loop.fmu_fast import try_fmu_compiled
from cosim.loop.master import simulate
from cosim.run.build import build_recorder, setup
from fmus import build_fmu
from fmus.systems import write_systems
from plants.fmu.options import FMUPlantOptions
from plants.fmu.plant import FMUPlant

sys.path.insert(0, str(Path(__file__).resolve().parent))
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)
from bench_fmu_loop import controller_alone, fmu_alone  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N = range(1, 5)


def scenario(ssd: Path, steps: int, tmp: Path) -> sc.Scenario:
    text = (ROOT / "scenarios" / "ssp_actuator.toml").read_text()
    text = text.replace('ssd = "../fmus-build/actuator_four_state.ssd"', f'ssd = "{ssd}"')
    text = text.replace("duration = 20.0", f"duration = {steps * 1e-3!r}")
    path = tmp / "ssp.toml"
    path.write_text(text)
    return sc.load(path)


def timed(run):
    """``run(n)`` timed: µs per step (less the loop's compile or cache load, which it returns, if any)."""
    def go(n: int) -> float:
        start = time.perf_counter()
        less = run(n) or 0.0
        return (time.perf_counter() - start - less) / n * 1e6
    return go


def jobs(scen, act, four):
    """``(system, {name: run(n)})``: each makes ``n`` steps of what it measures (``n`` <= the scenario's)."""
    s = setup(scen, 0)
    system, ctrl, ref, r = s.plant, s.controller, s.reference, scen.run
    h = r.step
    scratch = (np.zeros((64, 2)), np.zeros(8, np.int64), np.zeros(4))

    def closed(n):
        out = try_fmu_compiled(system, ctrl, ref, r.t0, h, n, [build_recorder(scen, s)], s.x0)
        assert out.steps == n, out
        return out.compile_s

    def generic(n):
        out = simulate(system, ctrl, ref, r.t0, h, n, [build_recorder(scen, s)], s.x0)
        assert out.steps == n, out

    def alone(plant, drift):
        def run(n):
            x0 = plant.reset()
            x = np.array(x0, dtype=float) if plant.output_names else np.ones(4)
            cf = plant.kernel_plan()        # held: its ``keep`` owns the buffers the plan's addresses point into
            cf = plant.observe_plan(cf) if plant.observe_names else cf
            assert fmu_alone(cf.plan, x, r.t0, h, n, drift, np.empty(4), *scratch) == 0
        return run

    def controller(n):
        ctrl.reset()
        controller_alone(ctrl.kernel_arrays(), np.array(s.x0, dtype=float), r.t0, h, n, ref.params())

    def python_step(plant):
        def run(n):
            u = np.full(4, 0.1)
            plant.reset()
            read = plant.observed if plant.observe_names else None
            for k in range(n):
                plant.step(k * h, h, u)
                if read is not None:
                    read((k + 1) * h)
                if plant.drift_names:
                    plant.drift()
        return run

    def python_controller(n):
        ctrl.reset()
        x = np.array(s.x0, dtype=float)
        for k in range(n):
            ctrl.step(k * h, x, *ref(k * h))

    return system, {"closed": closed, "actuator": alone(act, False), "plant": alone(four, True),
                    "controller": controller, "generic": generic, "py actuator": python_step(act),
                    "py plant": python_step(four), "py controller": python_controller}


COMPILED = ("closed", "actuator", "plant", "controller")


def objects(tmp: Path, steps: int):
    """The two components alone and :func:`jobs` of the system scenario of ``steps`` steps."""
    built = {n: build_fmu(n, tmp) for n in ("actuator_fmi2", "four_state_fmi2")}
    ssd = write_systems(tmp, built)["actuator_four_state.ssd"]
    # The actuator alone with K = 1: u = -tau stays bounded (K = 2 doubles it every step, to inf).
    act = FMUPlant(built["actuator_fmi2"], [f"u{i}" for i in N], [],
                   options=FMUPlantOptions(observe=[f"tau{i}" for i in N], start_values={"K": 1.0}))
    four = FMUPlant(built["four_state_fmi2"], [f"u{i}" for i in N], [f"x{i}" for i in N], [f"f{i}" for i in N])
    system, runs = jobs(scenario(ssd, steps, tmp), act, four)
    return (act, four, system), runs


def counted() -> None:
    """Instructions per step of the compiled jobs (callgrind: the machine's load does not change them)."""
    import callgrind

    with tempfile.TemporaryDirectory(prefix="bench-ssp-") as tmp:
        plants, runs = objects(Path(tmp), callgrind.LARGE)
        try:
            if "--child" in sys.argv:
                callgrind.count_child({k: runs[k] for k in COMPILED})
                return
            counts = callgrind.count(__file__, {k: runs[k] for k in COMPILED}, child_args=("--callgrind", "1"))
        finally:
            for p in plants:
                p.close()
    callgrind.report(counts, 12)
    parts = counts["actuator"] + counts["plant"] + counts["controller"]
    print(f"  ratio closed / (actuator + plant + controller): {counts['closed'] / parts:.2f}   (target <= 1.3)")


def main() -> None:
    args = options(__doc__, reps=5, steps=20000, callgrind=0, child=0)
    if args.callgrind:
        counted()
        return
    with tempfile.TemporaryDirectory(prefix="bench-ssp-") as tmp:
        plants, runs = objects(Path(tmp), args.steps)
        try:
            for run in runs.values():
                run(1000)       # warm-up: compile or load
            times = {name: [] for name in runs}
            for _ in range(args.reps):      # interleaved: a drift of the machine's load hits all alike
                for name, run in runs.items():
                    times[name].append(timed(run)(args.steps))
        finally:
            for p in plants:
                p.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    spread = {k: (max(v) - min(v)) / med[k] for k, v in times.items()}
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"SSP two-FMU plant (actuator -> four_state, CS, FMI 2.0), Lb-KAN, {args.steps} steps, median of "
          f"{args.reps} (us/step); load average {load} on {os.cpu_count()} CPUs")
    rows = [("(a) closed loop, compiled", "closed"), ("(b) actuator alone (set/doStep/get)", "actuator"),
            ("(c) plant alone (set/doStep/get x, f)", "plant"), ("(d) controller alone (compiled)", "controller")]
    for label, key in rows:
        print(f"    {label:40s}: {med[key]:8.2f}   (spread {spread[key]:.0%})")
    parts = med["actuator"] + med["plant"] + med["controller"]
    print(f"    {'sum b + c + d':40s}: {parts:8.2f}")
    print(f"    {'ratio a / (b + c + d)':40s}: {med['closed'] / parts:8.2f}   (target <= 1.3)")
    py = med["py actuator"] + med["py plant"] + med["py controller"]
    print("  for scale, the generic master and the Python steps of the parts:")
    print(f"    {'closed loop, generic master':40s}: {med['generic']:8.2f}")
    print(f"    {'sum of the Python steps':40s}: {py:8.2f}   (actuator {med['py actuator']:.2f}, plant "
          f"{med['py plant']:.2f}, controller {med['py controller']:.2f})")
    print(f"    {'ratio generic / Python parts':40s}: {med['generic'] / py:8.2f}")


if __name__ == "__main__":
    main()
