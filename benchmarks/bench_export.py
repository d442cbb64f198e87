"""Cost of one step of the exported Lb-KAN FMU (576 parameters), beside the Python component's step.

Prints, each the median of ``--reps`` repetitions of ``--steps`` steps
(after a warm-up), in µs per step:

* ``fmi2DoStep`` alone through fmpy's low-level call (the ctypes function
  fmpy binds, ``fmu.fmi2DoStep(component, t, h, True)``), inputs fixed: a
  full controller step (forward pass, law, back-propagation, update);
* one closed-loop exchange through fmpy's low-level calls: ``fmi2SetReal``
  of x, xd, xd_dot, ``fmi2GetReal`` of u, ``fmi2DoStep``;
* ``LyapunovController.step`` of the Python component (numba kernels) on
  the same inputs.

Usage: ``python benchmarks/bench_export.py [--reps 7] [--steps 20000]``
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.config import scenario as sc
from cosim.run.export_controller import export_controller
from cosim.run.build import build_controller, streams


def _median_us(run, steps: int, reps: int) -> float:
    run(steps // 10)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        run(steps)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(times)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20_000)
    args = ap.parse_args(argv)
    scen = sc.Scenario()
    h = scen.run.step
    x, xd, xd_dot = np.array([0.3, -0.2, 0.1, 0.4]), np.array([0.5, 0.1, -0.3, 0.2]), np.array([0.1, 0.0, 0.2, -0.1])
    with tempfile.TemporaryDirectory() as tmp:
        path, spec = export_controller(scen, Path(tmp) / "Controller.fmu", "lbkan", 0)
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(Path(tmp) / "unzipped")),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        names = [f"{g}[{i + 1}]" for g in ("x", "xd", "xd_dot") for i in range(4)]
        vin = (ctypes.c_uint * 12)(*[vr[n] for n in names])
        vals = (ctypes.c_double * 12)(*np.concatenate([x, xd, xd_dot]))
        vout = (ctypes.c_uint * 4)(*[vr[f"u[{i + 1}]"] for i in range(4)])
        out = (ctypes.c_double * 4)()
        c, do_step, set_real, get_real = fmu.component, fmu.fmi2DoStep, fmu.fmi2SetReal, fmu.fmi2GetReal
        set_real(c, vin, 12, vals)
        clock = iter(range(10**9))

        def do_steps(n):
            for _ in range(n):
                do_step(c, next(clock) * h, h, 1)

        def exchanges(n):
            for _ in range(n):
                set_real(c, vin, 12, vals)
                get_real(c, vout, 4, out)
                do_step(c, next(clock) * h, h, 1)

        us_do = _median_us(do_steps, args.steps, args.reps)
        us_ex = _median_us(exchanges, args.steps, args.reps)
        fmu.terminate()
        fmu.freeInstance()
    py = build_controller(scen, streams(0)[2], "lbkan")
    py.reset()

    def py_steps(n):
        for k in range(n):
            py.step(k * h, x, xd, xd_dot)

    us_py = _median_us(py_steps, args.steps, args.reps)
    print(f"exported Lb-KAN FMU ({spec.network.num_params} parameters, FMI 2.0, fmpy low-level calls), "
          f"median of {args.reps} x {args.steps} steps:")
    print(f"  fmi2DoStep                              {us_do:6.2f} us")
    print(f"  fmi2SetReal + fmi2GetReal + fmi2DoStep  {us_ex:6.2f} us")
    print(f"Python component LyapunovController.step  {us_py:6.2f} us  ({us_py / us_do:.1f}x the doStep)")


if __name__ == "__main__":
    main()
