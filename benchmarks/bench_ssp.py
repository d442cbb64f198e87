"""Cost of an SSP system plant: the two-FMU split plant (actuator_fmi2 ahead of four_state_fmi2, CS, FMI 2.0)
in the Lb-KAN closed loop, next to the sum of its parts' steps, measured side by side in one run.

Prints (medians of ``--reps`` repetitions, after a warm-up), µs per step:

* ``actuator``, ``plant``: each component's ``FMUPlant.step`` alone in a plain loop;
* ``controller``: ``LbKANController.step`` alone (KAN (4,6,4,4), the sinusoidal reference);
* ``system closed loop``: ``cosim.loop.master.simulate`` of the controller on the
  :class:`plants.ssp.system.SSPPlant` (Gauss–Seidel), and its ratio to the sum of the
  three above (issue 28's target: <= 1.3; the system runs in the generic master, the
  compiled FMU loop over a list of components is not built);
* ``system step alone``: ``SSPPlant.step`` in a plain loop (the system's own share);
* ``one FMU closed loop``: the same controller on ``four_state_fmi2`` alone in the same
  generic master, for scale (the master's own cost).

Usage: ``PYTHONPATH=. python benchmarks/bench_ssp.py [--reps 5] [--steps 20000]``
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.loop.master import simulate
from cosim.loop.reference import Sinusoid
from fmus import build_fmu
from fmus.systems import write_systems
from lbkan_fmu.controller import LbKANController
from lbkan_fmu.networks.kan import KAN
from plants.fmu.options import FMUPlantOptions
from plants.fmu.plant import FMUPlant
from plants.ssp.system import SSPPlant

sys.path.insert(0, str(Path(__file__).resolve().parent))
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)

H = 1e-3
N = range(1, 5)


def us_per_step(run, steps: int) -> float:
    t = time.perf_counter()
    run(steps)
    return (time.perf_counter() - t) / steps * 1e6


def step_loop(plant):
    """The component's step and the read of its outputs (the actuator's tau are observed outputs)."""
    def run(steps):
        u = np.full(4, 0.1)
        plant.reset()
        read = plant.observed if plant.observe_names else None
        for k in range(steps):
            plant.step(k * H, H, u)
            if read is not None:
                read((k + 1) * H)
    return run


def controller_loop(ctrl, ref):
    def run(steps):
        ctrl.reset()
        x = np.ones(4)
        for k in range(steps):
            t = k * H
            ctrl.step(t, x, *ref(t))
    return run


def closed_loop(plant, ctrl, ref):
    def run(steps):
        out = simulate(plant, ctrl, ref, 0.0, H, steps, x0=np.ones(4))
        assert out.steps == steps, out
    return run


def main() -> None:
    args = options(__doc__, reps=5, steps=20000)
    with tempfile.TemporaryDirectory(prefix="bench-ssp-") as tmp:
        built = {n: build_fmu(n, Path(tmp)) for n in ("actuator_fmi2", "four_state_fmi2")}
        ssd = write_systems(Path(tmp), built)["actuator_four_state.ssd"]
        kan = KAN((4, 6, 4, 4))
        ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.3), np.full(4, 0.5))
        ctrl = LbKANController(kan, H, kan.init_params(np.random.default_rng(0)))
        act = FMUPlant(built["actuator_fmi2"], [f"u{i}" for i in N], [],
                       options=FMUPlantOptions(observe=[f"tau{i}" for i in N]))
        four = FMUPlant(built["four_state_fmi2"], [f"u{i}" for i in N], [f"x{i}" for i in N], [f"f{i}" for i in N])
        system = SSPPlant(ssd, [f"actuator.u{i}" for i in N], [f"plant.x{i}" for i in N],
                          [f"plant.f{i}" for i in N])
        runs = {"actuator": step_loop(act), "plant": step_loop(four), "controller": controller_loop(ctrl, ref),
                "system closed loop": closed_loop(system, ctrl, ref), "system step alone": step_loop(system),
                "one FMU closed loop": closed_loop(four, ctrl, ref)}
        try:
            for run in runs.values():
                run(1000)       # warm-up: JIT cache load
            times = {name: statistics.median(us_per_step(run, args.steps) for _ in range(args.reps))
                     for name, run in runs.items()}
        finally:
            for p in (act, four, system):
                p.close()
    parts = times["actuator"] + times["plant"] + times["controller"]
    print(f"SSP two-FMU plant, {args.steps} steps, median of {args.reps} (us/step):")
    for name, t in times.items():
        print(f"    {name:22s}: {t:8.2f}")
    print(f"    sum of the parts      : {parts:8.2f}")
    print(f"    ratio system / parts  : {times['system closed loop'] / parts:8.2f}   (target <= 1.3)")


if __name__ == "__main__":
    main()
