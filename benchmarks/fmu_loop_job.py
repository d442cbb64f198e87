"""The counted job of ``bench_fmu_loop.py --callgrind 1``: the compiled FMU loop of one tree, n steps a call.

Run with ``PYTHONPATH`` set to the tree measured (this one or an older commit's worktree) and the
folder of FMUs the parent built once (so that both trees drive the very same binaries):

* ``python benchmarks/fmu_loop_job.py FMU_DIR`` loads (or compiles) every case's loop, natively;
* ``python benchmarks/fmu_loop_job.py --child 1 FMU_DIR`` under ``valgrind --tool=callgrind``:
  :func:`callgrind.count_child` counts each case around 1000 and 3000 steps.

A call ``run(n)`` is one :func:`cosim.loop.fmu_fast.try_fmu_compiled` of the paper scenario's
controller on the project's ``four_state`` FMU over n steps, with a fresh Recorder: its set-up (the
FMU's reset, the kernel plan, the Recorder's arrays) is the same for every n and cancels in the
difference.  It imports only what both the tree of issue 30 (43ed786) and this one have, with the
two spellings where they differ (``setup``'s module, the Recorder's arguments).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import callgrind                # (this folder: the scripts run as `python benchmarks/...`)

from cosim.config import scenario as sc
from cosim.loop.fmu_fast import try_fmu_compiled
from cosim.loop.observers import Recorder
from tests.scenario_text import paper_fmu

try:
    from cosim.run.build import setup
except ImportError:             # before the composition root (43ed786)
    from cosim.run.runner import setup
try:
    from cosim.loop.recording import RecordingPlan
except ImportError:             # the Recorder took the plan's numbers as arguments
    RecordingPlan = None

#: The cases counted: (FMU file stem, interface).
CASES = {"FMI 2.0 CS": ("four_state_fmi2", "cs"), "FMI 3.0 CS": ("four_state_fmi3", "cs"),
         "FMI 2.0 ME (RK4)": ("four_state_fmi2", "me")}


def _recorder(scen, ctrl, drift) -> Recorder:
    r, sample = scen.run, ctrl.sample
    shape = dict(snapshot_every=max(1, round(r.snapshot_every / r.step)), n_params=sample.theta.size,
                 n_nodes=sample.node_ranges.shape[1])
    if RecordingPlan is None:
        return Recorder(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from, drift=drift, **shape)
    return Recorder(RecordingPlan(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from, **shape),
                    drift=drift)


def job(fmu: Path, interface: str, tmp: Path, steps: int = callgrind.LARGE):
    """``run(n)``: the compiled FMU loop over n ≤ ``steps`` steps (the plant reset each call)."""
    path = tmp / f"{fmu.stem}-{interface}.toml"
    path.write_text(paper_fmu(fmu, steps * 1e-3, interface=interface) + "[plant.start_values]\n")
    scen = sc.load(path)
    s = setup(scen, 0)
    r = scen.run

    def run(n: int) -> None:
        rec = _recorder(scen, s.controller, s.plant.drift)
        out = try_fmu_compiled(s.plant, s.controller, s.reference, r.t0, r.step, n, [rec], s.x0)
        assert out is not None and out.steps == n, out
    return run


def jobs(fmu_dir: Path, tmp: Path) -> dict:
    return {name: job(fmu_dir / f"{stem}.fmu", iface, tmp) for name, (stem, iface) in CASES.items()}


def main() -> None:
    fmu_dir = Path(sys.argv[-1])     # (the child: `--child 1 FMU_DIR`)
    with tempfile.TemporaryDirectory(prefix="fmu-loop-job-") as tmp:
        runs = jobs(fmu_dir, Path(tmp))
        if "--child" in sys.argv:
            callgrind.count_child(runs)
        else:
            for run in runs.values():
                run(10)


if __name__ == "__main__":
    main()
