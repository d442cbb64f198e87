"""Cost of the FMU plant: per-step overhead, the Lb-KAN + FMU closed loop, and resource leaks.

Prints (medians of ``--reps`` repetitions, after a warm-up):

(a) µs per step of ``cosim.loop.master.simulate`` driving the ``four_state_fmi2``
    co-simulation FMU through :class:`plants.fmu.plant.FMUPlant` with a trivial
    controller (``u = -x``) and a constant reference, divided by a bare fmpy
    loop on the same FMU in the same run (``FMU2Slave.setReal``, ``doStep``,
    ``getReal``, and the same ``u = -x``).  Target: ratio <= 1.3.
    ``FMUPlant.step`` in a plain loop (no master) and the model-exchange
    path (the plant's own RK4) are printed for scale.
(b) µs per step of the full closed loop: ``LbKANController(KAN((4,6,4,4)))``,
    ``cosim.loop.reference.Sinusoid`` and the FMU plant (fmi2 CS), next to the
    built-in plant through the same generic master.
(c) 1000 consecutive create / reset / run(100 steps) / close cycles of
    ``FMUPlant`` in this process: resident memory after cycle 50 and after
    cycle 1000, and the growth in percent.  Target: < 5 %.

The FMUs are built into a temporary folder with ``fmus.build_all``.

Usage: ``PYTHONPATH=. python benchmarks/bench_fmu.py [--reps 5] [--steps 20000] [--cycles 1000]``
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.loop.master import simulate
from cosim.loop.reference import Sinusoid
from fmus import build_all
from lbkan_fmu.controller import LbKANController
from lbkan_fmu.networks.kan import KAN
from plants import FourStatePlant
from plants.fmu.archive import extract_fmu
from plants.fmu.plant import FMUPlant, FMUPlantOptions

# The trivial controller and the constant reference are the FMU-plant tests' own (tests/ is not installed).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.fmu_plant_helpers import NegX, const_reference  # noqa: E402
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)

X, U, F = ["x1", "x2", "x3", "x4"], ["u1", "u2", "u3", "u4"], ["f1", "f2", "f3", "f4"]
H = 1e-3


def us_per_step(run, steps: int) -> float:
    t = time.perf_counter()
    run(steps)
    return (time.perf_counter() - t) / steps * 1e6


def master_run(plant, controller, reference):
    def run(steps):
        out = simulate(plant, controller, reference, 0.0, H, steps, x0=np.ones(4))
        assert out.steps == steps, out
    return run


def plant_only_run(plant):
    """``FMUPlant.step`` in a plain loop with the same ``u = -x``: the plant's own share."""
    def run(steps):
        u = np.empty(4)
        y = plant.reset(np.ones(4))
        for k in range(steps):
            np.negative(y, out=u)
            y = plant.step(k * H, H, u)
    return run


def bare_fmpy_run(path: Path):
    """The reference loop: fmpy's own FMU2Slave methods, lists in and out, the same ``u = -x``."""
    md = read_model_description(str(path))
    unzipdir = extract_fmu(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bare")
    fmu.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vr_u, vr_x = [vr[n] for n in U], [vr[n] for n in X]

    def run(steps):
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal(vr_x, [1.0] * 4)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        x = fmu.getReal(vr_x)
        for k in range(steps):
            fmu.setReal(vr_u, [-v for v in x])
            fmu.doStep(k * H, H)
            x = fmu.getReal(vr_x)
        fmu.terminate()

    def close():
        fmu.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return run, close


def overhead(paths, reps: int, steps: int) -> None:
    bare, close_bare = bare_fmpy_run(paths["four_state_fmi2"])
    cs = FMUPlant(paths["four_state_fmi2"], U, X, F, options=FMUPlantOptions(kind="cs"))
    me = FMUPlant(paths["four_state_fmi2"], U, X, F, options=FMUPlantOptions(kind="me"))
    runs = {"master + FMUPlant (fmi2 CS)": master_run(cs, NegX(), const_reference()),
            "FMUPlant.step alone (fmi2 CS)": plant_only_run(cs),
            "bare fmpy loop (fmi2 CS)": bare,
            "master + FMUPlant (fmi2 ME, RK4)": master_run(me, NegX(), const_reference())}
    try:
        for run in runs.values():
            run(1000)       # warm-up
        times = {name: [] for name in runs}
        for _ in range(reps):       # interleaved, so drifts in machine load hit all alike
            for name, run in runs.items():
                times[name].append(us_per_step(run, steps))
    finally:
        cs.close()
        me.close()
        close_bare()
    med = {name: statistics.median(t) for name, t in times.items()}
    print(f"(a) per-step cost, {steps} steps, median of {reps}:")
    for name, value in med.items():
        print(f"    {name:38s}: {value:7.2f} us/step")
    ratio = med["master + FMUPlant (fmi2 CS)"] / med["bare fmpy loop (fmi2 CS)"]
    alone = med["FMUPlant.step alone (fmi2 CS)"] / med["bare fmpy loop (fmi2 CS)"]
    print(f"    ratio master+FMUPlant / bare fmpy     : {ratio:7.2f}  (target <= 1.3)")
    print(f"    ratio FMUPlant.step alone / bare fmpy : {alone:7.2f}")


def closed_loop(paths, reps: int, steps: int) -> None:
    kan = KAN((4, 6, 4, 4))
    theta0 = kan.init_params(np.random.default_rng(0))
    ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.3), np.full(4, 0.5))
    fmu = FMUPlant(paths["four_state_fmi2"], U, X, F, options=FMUPlantOptions(kind="cs"))
    plants = {"Lb-KAN + FMU (fmi2 CS)": fmu, "Lb-KAN + built-in plant, same master": FourStatePlant()}
    ctrl = LbKANController(kan, H, theta0)
    try:
        runs = {name: master_run(p, ctrl, ref) for name, p in plants.items()}
        for run in runs.values():
            run(1000)       # warm-up: JIT cache load
        times = {name: [us_per_step(run, steps) for _ in range(reps)] for name, run in runs.items()}
    finally:
        fmu.close()
    print(f"(b) closed loop, {steps} steps, median of {reps}:")
    for name, t in times.items():
        print(f"    {name:38s}: {statistics.median(t):7.2f} us/step")


def rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:     # not Linux: peak RSS is the best stand-in
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def cycles(paths, n_cycles: int) -> None:
    u = np.zeros(4)
    start = time.perf_counter()
    at_50 = None
    for i in range(n_cycles):
        plant = FMUPlant(paths["four_state_fmi2"], U, X, F)
        plant.reset(np.ones(4))
        for k in range(100):
            plant.step(k * H, H, u)
        plant.close()
        if i + 1 == min(50, n_cycles):
            at_50 = rss_bytes()
    end = rss_bytes()
    wall = time.perf_counter() - start
    print(f"(c) {n_cycles} create/reset/run(100)/close cycles: {wall / n_cycles * 1e3:.2f} ms/cycle")
    print(f"    resident memory after cycle   50: {at_50 / 2**20:8.1f} MiB")
    print(f"    resident memory after cycle {n_cycles}: {end / 2**20:8.1f} MiB")
    print(f"    growth                          : {100 * (end - at_50) / at_50:8.2f} %  (target < 5 %)")


def main() -> None:
    args = options(__doc__, reps=5, steps=20_000, cycles=1000)
    with tempfile.TemporaryDirectory(prefix="bench-fmu-") as tmp:
        paths = build_all(Path(tmp) / "fmus")
        overhead(paths, args.reps, args.steps)
        closed_loop(paths, args.reps, args.steps // 2)
        cycles(paths, args.cycles)


if __name__ == "__main__":
    main()
