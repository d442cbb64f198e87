"""Cost of an SSP component in a process of its own (plants/ssp/instance_process.py) against the same in-process.

The actuator FMU (``actuator_fmi2``, ``tau = K u``, K = 1, CS, FMI 2.0) stepped as the SSP master
steps a component: ``step(t, h, u)`` then ``observed(t + h)`` (its outputs ``tau``), ``--steps``
steps, medians of ``--reps`` repetitions (interleaved, after a warm-up), µs per step:

* ``in-process``: an :class:`plants.fmu.plant.FMUPlant` (the generic master's component);
* ``own process``: an :class:`plants.ssp.instance_process.InstanceProcess` over the same FMU (one
  request and one reply through a socket pair per step, the outputs brought back with the states);

* ``bare round trip``: one small pickled message there and back through a socket pair to an echoing
  child (the floor of the proxy's cost on this machine, no FMU);

and the start-up of the proxy (a Python child importing the FMU plant, building it), once per
component and run.  Wall-clock times: the machine's load shows in them (the load average is
printed); the round trip is two context switches, which a loaded machine delays most.

Usage: ``PYTHONPATH=. python benchmarks/bench_ssp_instances.py [--reps 5] [--steps 20000]``
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fmus import build_fmu
from plants.fmu.options import FMUPlantOptions
from plants.fmu.plant import FMUPlant
from plants.ssp.instance_process import InstanceProcess

sys.path.insert(0, str(Path(__file__).resolve().parent))
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)

N = range(1, 5)


def stepping(plant, h: float = 1e-3):
    """``run(n)``: n master steps of ``plant`` (step, then its observed outputs), µs per step."""
    def run(n: int) -> float:
        u = np.full(4, 0.1)
        plant.reset()
        start = time.perf_counter()
        for k in range(n):
            plant.step(k * h, h, u)
            plant.observed((k + 1) * h)
        return (time.perf_counter() - start) / n * 1e6
    return run


def _echo(conn) -> None:
    while True:
        try:
            conn.send(conn.recv())
        except EOFError:
            return


def bare_round_trip():
    """``(run(n), close)``: n round trips of ``(t, h, u)`` to an echoing child, µs each."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    mine, theirs = ctx.Pipe(duplex=True)
    proc = ctx.Process(target=_echo, args=(theirs,), daemon=True)
    proc.start()
    theirs.close()

    def run(n: int) -> float:
        u = np.full(4, 0.1)
        start = time.perf_counter()
        for k in range(n):
            mine.send(("step", k * 1e-3, 1e-3, u))
            mine.recv()
        return (time.perf_counter() - start) / n * 1e6

    def close():
        mine.close()
        proc.join()
    return run, close


def main() -> None:
    args = options(__doc__, reps=5, steps=20000)
    with tempfile.TemporaryDirectory(prefix="bench-ssp-inst-") as tmp:
        fmu = build_fmu("actuator_fmi2", Path(tmp))
        opts = FMUPlantOptions(kind="cs", observe=tuple(f"tau{i}" for i in N), start_values={"K": 1.0})
        ins = [f"u{i}" for i in N]
        local = FMUPlant(fmu, ins, [], None, opts)
        starts = []
        for _ in range(args.reps):
            t = time.perf_counter()
            InstanceProcess("actuator", fmu, ins, [], None, opts).close()
            starts.append(time.perf_counter() - t)
        remote = InstanceProcess("actuator", fmu, ins, [], None, opts)
        echo, stop = bare_round_trip()
        try:
            runs = {"in-process": stepping(local), "own process": stepping(remote), "bare round trip": echo}
            for run in runs.values():
                run(1000)       # warm-up
            times = {k: [] for k in runs}
            for _ in range(args.reps):
                for k, run in runs.items():
                    times[k].append(run(args.steps))
        finally:
            stop()
            remote.close()
            local.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"SSP component actuator_fmi2 (CS, FMI 2.0) as the master steps it, {args.steps} steps, median of "
          f"{args.reps} (us/step); load average {load} on {os.cpu_count()} CPUs")
    for k, v in med.items():
        print(f"    {k:30s}: {v:8.2f}   (spread {(max(times[k]) - min(times[k])) / v:.0%})")
    print(f"    {'ratio own / in-process':30s}: {med['own process'] / med['in-process']:8.1f}")
    print(f"    {'extra per step':30s}: {med['own process'] - med['in-process']:8.2f}")
    print(f"    {'start-up of the child (s)':30s}: {statistics.median(starts):8.3f}   (median of {args.reps})")


if __name__ == "__main__":
    main()
