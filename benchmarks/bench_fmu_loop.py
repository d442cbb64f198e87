"""The compiled FMU loop (``"loop": "fmu-compiled"``) against its parts, each in compiled code, in one run.

For the project's ``four_state`` FMU, FMI 2.0 and 3.0 co-simulation, prints the
median µs per step of ``--reps`` repetitions (interleaved, after a warm-up) of:

(a) the closed loop: :func:`cosim.loop.fmu_fast.try_fmu_compiled` with the
    paper scenario's controller (the default :class:`cosim.config.scenario.Scenario`:
    Lb-KAN ``[4, 6, 4, 4]``, 576 parameters), its sinusoid and the Recorder;
(b) the FMU alone: a compiled loop that makes only the FMU calls of a step
    (:func:`plants.fmu.step_kernels.plant_step`: ``set`` the inputs, ``doStep``,
    ``get`` the states; ``u = −x``) — and, as the closed loop also does, ``get``
    the drift outputs (printed with and without);
(c) the controller alone: a compiled loop of the reference and
    :func:`lbkan_fmu.lyapunov.lb_step` with no plant (``x`` integrates ``u``);

and the ratio a / (b + c), target ≤ 1.5.  For model exchange (the master's
RK4, FMI 2.0): the closed loop against (4 derivative evaluations, each with
its ``setTime`` and ``setContinuousStates``, in compiled code) + (c), and
the FMU's whole model-exchange step alone for scale.  The FMU generic loop
(:func:`cosim.loop.master.simulate`) is printed for scale.

``--callgrind 1`` counts instructions per step of (a) instead, which the machine's load does not
change: :mod:`fmu_loop_job` (this folder) runs each case's compiled loop under ``valgrind
--tool=callgrind``, instrumented around 1000 and 3000 steps (:mod:`callgrind`; the difference over 2000
steps cancels the set-up; the native warm-up compiles for valgrind's CPU, :func:`callgrind.valgrind_cpu`,
so the child loads its kernels).  ``--other TREE`` counts that tree too (an older commit's ``git worktree``,
``PYTHONPATH`` set to it, its own numba cache), on the same FMU binaries, and prints new / old.

Usage: ``PYTHONPATH=. python benchmarks/bench_fmu_loop.py [--reps 5] [--steps 20000]``
``[--callgrind 0] [--other TREE]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.loop.fmu_fast import try_fmu_compiled
from cosim.loop.master import simulate
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.signals import sinusoid_into
from cosim.run.build import setup
from fmus import build_all
from lbkan_fmu.jit import kernel
from lbkan_fmu.lyapunov import lb_step, unpack
from plants.fmu.step_kernels import plant_step, read_drift, rhs

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))
from tests.scenario_text import paper_fmu  # noqa: E402


@kernel
def fmu_alone(plan, x, t0, h, steps, drift, f, warn, irep, frep):
    """Only the FMU calls of each step (and ``u = −x``); the status of a failed step, else 0."""
    u = np.empty(x.shape[0])
    for k in range(steps):
        for i in range(x.shape[0]):
            u[i] = -x[i]
        if drift and read_drift(plan, f, warn, irep, frep):
            return 1
        if plant_step(plan, t0 + k * h, h, u, x, warn, irep, frep):
            return 1
    return 0


@kernel
def derivatives_alone(plan, t0, h, steps, warn, irep, frep):
    """4 derivative evaluations per step (RK4's), each with ``setTime`` and ``setContinuousStates``."""
    a = plan.addr
    for k in range(steps):
        t = t0 + k * h
        if rhs(plan, t, a[0], a[2], warn, irep, frep) or rhs(plan, t + h / 2, a[1], a[3], warn, irep, frep):
            return 1
        if rhs(plan, t + h / 2, a[1], a[4], warn, irep, frep) or rhs(plan, t + h, a[1], a[5], warn, irep, frep):
            return 1
    return 0


@kernel
def controller_alone(ctrl, x, t0, h, steps, ref):
    """The reference and the fused Lyapunov step, ``x`` integrating ``u`` (no plant); ``Σ‖θ̂‖``."""
    n = x.shape[0]
    e, u, xd, xd_dot = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    kind, theta, state, ip, fp, wk, g, gains, ranges = unpack(ctrl)
    total = 0.0
    for k in range(steps):
        sinusoid_into(t0 + k * h, ref, xd, xd_dot)
        total += lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, wk, g, e, gains, h, u, ctrl.phi, ranges)
        for i in range(n):
            x[i] += h * u[i]
    return total


def _scenario(fmu: Path, interface: str, steps: int, tmp: Path) -> sc.Scenario:
    path = tmp / f"{fmu.stem}-{interface}.toml"
    path.write_text(paper_fmu(fmu, steps * 1e-3, interface=interface) + "[plant.start_values]\n")
    return sc.load(path)


def _recorder(scen, ctrl, drift) -> Recorder:
    r, sample = scen.run, ctrl.sample
    plan = RecordingPlan(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from,
                         snapshot_every=max(1, round(r.snapshot_every / r.step)), n_params=sample.theta.size,
                         n_nodes=sample.node_ranges.shape[1])
    return Recorder(plan, drift=drift)


def _timers(scen):
    """``{name: run()}`` of one FMU scenario's loops; each returns its µs per step."""
    s = setup(scen, 0)
    plant, ctrl, ref = s.plant, s.controller, s.reference
    r = scen.run
    n = r.n_steps
    scratch = (np.zeros((64, 2)), np.zeros(8, np.int64), np.zeros(4))

    def closed():
        rec = _recorder(scen, ctrl, plant.drift)
        start = time.perf_counter()
        out = try_fmu_compiled(plant, ctrl, ref, r.t0, r.step, n, [rec], s.x0)
        assert out.steps == n, out
        return (time.perf_counter() - start - out.compile_s) / n * 1e6

    def generic():
        rec = _recorder(scen, ctrl, plant.drift)
        start = time.perf_counter()
        simulate(plant, ctrl, ref, r.t0, r.step, n, [rec], s.x0)
        return (time.perf_counter() - start) / n * 1e6

    def alone(drift):
        def run():
            x = np.array(plant.reset(s.x0))
            cf = plant.kernel_plan()        # held: its ``keep`` owns the buffers the plan's addresses point into
            plan = cf.plan
            start = time.perf_counter()
            assert fmu_alone(plan, x, r.t0, r.step, n, drift, np.empty(4), *scratch) == 0
            return (time.perf_counter() - start) / n * 1e6
        return run

    def derivatives():
        plant.reset(s.x0)
        cf = plant.kernel_plan()
        plan = cf.plan
        start = time.perf_counter()
        assert derivatives_alone(plan, r.t0, r.step, n, *scratch) == 0
        return (time.perf_counter() - start) / n * 1e6

    def controller():
        ctrl.reset()
        x = np.array(s.x0)
        start = time.perf_counter()
        controller_alone(ctrl.kernel_arrays(), x, r.t0, r.step, n, ref.params())
        return (time.perf_counter() - start) / n * 1e6

    timers = {"closed": closed, "fmu": alone(False), "fmu+drift": alone(True), "ctrl": controller}
    if plant.kind == "me":
        timers["derivatives"] = derivatives
    return plant, timers, generic


def measure(paths, steps: int, reps: int, tmp: Path) -> None:
    cases = {"FMI 2.0 CS": ("four_state_fmi2", "cs"), "FMI 3.0 CS": ("four_state_fmi3", "cs"),
             "FMI 2.0 ME (RK4)": ("four_state_fmi2", "me")}
    built = {}
    try:
        for name, (fmu, iface) in cases.items():
            built[name] = _timers(_scenario(paths[fmu], iface, steps, tmp))
            for run in built[name][1].values():
                run()       # warm-up: compile or load
        times = {name: {k: [] for k in b[1]} for name, b in built.items()}
        generic = {name: b[2]() for name, b in built.items()}      # once: the Python loop, for scale
        for _ in range(reps):      # interleaved, so drifts in machine load hit all alike
            for name, (_, timers, _) in built.items():
                for key, run in timers.items():
                    times[name][key].append(run())
    finally:
        for plant, _, _ in built.values():
            plant.close()
    print(f"per-step cost, {steps} steps, median of {reps} (µs/step); spread = (max - min) / median")
    for name, t in times.items():
        med = {k: statistics.median(v) for k, v in t.items()}
        spread = {k: (max(v) - min(v)) / statistics.median(v) for k, v in t.items()}
        print(f"  {name}:")
        print(f"    (a) closed loop, compiled           : {med['closed']:7.2f}   (spread {spread['closed']:.0%})")
        print(f"    (b) FMU alone (set/doStep/get)       : {med['fmu']:7.2f}   (spread {spread['fmu']:.0%})")
        print(f"        FMU alone + drift get            : {med['fmu+drift']:7.2f}")
        print(f"    (c) controller alone (lb_step)       : {med['ctrl']:7.2f}   (spread {spread['ctrl']:.0%})")
        print(f"        generic Python loop, for scale   : {generic[name]:7.2f}")
        if "derivatives" in med:
            d = med["derivatives"]
            print(f"        4 derivative evaluations alone   : {d:7.2f}")
            print(f"    ratio a / (4 evaluations + c)        : {med['closed'] / (d + med['ctrl']):7.2f}  (target <= 1.5)")
            print(f"    ratio a / (ME step alone + c)        : {med['closed'] / (med['fmu'] + med['ctrl']):7.2f}")
        else:
            print(f"    ratio a / (b + c)                    : {med['closed'] / (med['fmu'] + med['ctrl']):7.2f}"
                  "  (target <= 1.5)")
            print(f"    ratio a / (b with drift + c)         : {med['closed'] / (med['fmu+drift'] + med['ctrl']):7.2f}")


def counted(fmu_dir: Path, other: str) -> None:
    """Instructions per step of each case's compiled loop in this tree (and ``other``), one table."""
    sys.path.insert(0, str(HERE / "benchmarks"))
    import callgrind
    from fmu_loop_job import CASES

    trees = {"new": HERE, **({"old": Path(other).resolve()} if other else {})}
    job = str(HERE / "benchmarks" / "fmu_loop_job.py")
    per_step, cpu = {}, callgrind.valgrind_cpu()
    for name, tree in trees.items():
        # valgrind's CPU for the native warm-up too: the child loads what it compiled (callgrind.valgrind_cpu)
        env = {**os.environ, "PYTHONPATH": str(tree), **cpu}
        if tree != HERE:        # its own numba cache: the other tree's kernels are other code
            env["LBKAN_FMU_CACHE_DIR"] = str(Path(tempfile.gettempdir()) / f"bench-fmu-loop-{tree.name}")
        warm = subprocess.run([sys.executable, job, str(fmu_dir)], env=env, cwd=tree)
        if warm.returncode:
            sys.exit(f"bench_fmu_loop: the job in {tree} failed (exit {warm.returncode})")
        per_step[name] = callgrind.count(job, dict.fromkeys(CASES), child_args=(str(fmu_dir),), env=env,
                                         warm=False)
        print(f"{name} ({tree}): " + ", ".join(f"{c} {v:,.0f}" for c, v in per_step[name].items()), flush=True)
    print("instructions per step of the compiled FMU loop (callgrind, "
          f"{callgrind.LARGE} steps minus {callgrind.SMALL}):")
    for case in CASES:
        line = "   ".join(f"{name} {per_step[name][case]:9,.0f}" for name in trees)
        ratio = f"   new / old {per_step['new'][case] / per_step['old'][case]:.3f}" if other else ""
        print(f"  {case:18s} {line}{ratio}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--callgrind", type=int, default=0)
    ap.add_argument("--other", default="")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fmu-loop-") as tmp:
        paths = build_all(Path(tmp) / "fmus")
        if args.callgrind:
            counted(Path(tmp) / "fmus", args.other)
        else:
            measure(paths, args.steps, args.reps, Path(tmp))


if __name__ == "__main__":
    main()
