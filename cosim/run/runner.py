"""One run from (scenario, seed): execute what :mod:`cosim.run.build` builds, write the results.

The objects (plant, controller, reference, x(0), the Recorder) come from the composition root
:mod:`cosim.run.build`; this module chooses the loop, runs it, and writes the run folder.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from lbkan_fmu.errors import RunError
from cosim.loop.master import FAILED, Outcome, simulate
from cosim.run.build import build_recorder, close_controller, setup
from cosim.run.companions import companion_arrays, metrics_checked, write_strings
from cosim.loop.inputs import InputsObserver
from cosim.loop.observers import Recorder
from cosim.loop.step_response import step_summary
from cosim.loop.step_size import check_step
from cosim.storage.run_folder import write_run


#: Names of the loops a run can take (summary.json ``"loop"``; ``fmu-compiled``: :mod:`cosim.loop.fmu_fast`).
FUSED, FMU_COMPILED, GENERIC = "fused", "fmu-compiled", "generic"
LOOPS = (FUSED, FMU_COMPILED, GENERIC)

_log = logging.getLogger(__name__)


def execute(scenario: sc.Scenario, seed: int, fast: bool = True, kind: str | None = None, observers=(),
            log_file=None, out: Path | None = None):
    """Run one seeded scenario with the controller ``kind``; return ``(summary, recorder, outcome, setup)``.

    ``observers`` are extra observers (they make the run take the generic
    loop); ``log_file`` receives an FMU plant's log messages.  With ``out``
    the time series streams into that run folder as the run goes
    (:class:`cosim.storage.chunks.ChunkWriter`; memory bounded whatever the
    duration, a run the disk cannot hold refused before it starts) and
    :func:`write_results` completes the folder; without it the recorder keeps
    the whole run in memory.

    The summary's ``"loop"`` names the loop that ran (:data:`LOOPS`): ``"fused"``
    (:func:`cosim.loop.fused.try_fused`, the built-in plant), ``"fmu-compiled"``
    (:func:`cosim.loop.fmu_fast.try_fmu_compiled`, an FMU plant), both with a Lyapunov-based
    controller, or ``"generic"`` (:func:`cosim.loop.master.simulate`) with ``"loop_reason"``
    saying why.  Where the objects would have fitted a compiled loop (extra observers, an FMU's
    features), the reason is also logged as a warning; ``fast=False`` and other controllers are not.
    """
    from cosim.loop.fused import fused_unfit, try_fused

    s = setup(scenario, seed, kind, log_file)
    r = scenario.run
    ctrl = s.controller
    rec = build_recorder(scenario, s, out)
    fmu = fast and scenario.plant.kind in ("fmu", "ssp")     # one FMU, or an SSP system of FMUs
    if not fast:
        reason = "fast path off (fast=False)"
    elif fmu:   # an FMU plant's compiled loop, or why not (logged where the controller would have fitted)
        from cosim.loop.fmu_fast import fmu_reason, try_fmu_compiled
        reason = fmu_reason(s.plant, ctrl, s.reference, [rec, *rec.companions, *observers])
    else:       # an input map of the first-order law is expected there, not warned about
        reason = fused_unfit(s.plant, ctrl, s.reference, [rec])
    observers = [*rec.companions, *observers]
    start = time.perf_counter()
    try:
        check_step(r.step, ctrl, rec)       # the run owns h: the controller's and the recorder's copies agree
        outcome = None
        if fmu and not reason:
            outcome = try_fmu_compiled(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec, *observers],
                                       s.x0, state_limit=r.state_limit, inject=s.inject, measure=s.measure)
            reason = "" if outcome is not None else "try_fmu_compiled declined"
        elif not reason:
            extra = [o for o in observers if not (type(o) is InputsObserver and o.controller is ctrl)]
            if extra:
                reason = f"extra observers ({', '.join(type(o).__name__ for o in extra)})"
            else:       # with the v and clipped series of an input map (the order-2 law's)
                outcome = try_fused(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec, *observers], s.x0,
                                    state_limit=r.state_limit, measure=s.measure)
                reason = "" if outcome is not None else "try_fused declined"
            if reason:
                _log.warning("%s on %s: generic loop, not the fused one: %s", ctrl.name, scenario.plant.kind,
                             reason)
        if outcome is None:
            try:
                outcome = simulate(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec, *observers], s.x0,
                                   state_limit=r.state_limit, inject=s.inject, measure=s.measure)
            except RunError as exc:     # an FMI Error or Fatal: the samples up to the last good step are kept
                outcome = Outcome(rec.steps, r.t0 + rec.steps * r.step, FAILED, str(exc))
    except BaseException:
        if rec.sink is not None:
            rec.sink.discard()
        raise
    finally:
        try:
            s.plant.close()
        finally:
            close_controller(ctrl)
    wall = time.perf_counter() - start - outcome.compile_s
    outcome = metrics_checked(outcome, rec)
    final = ctrl.sample
    t_last = _last_sample_time(outcome, rec, r)
    if t_last is not None:      # a run that ended early: θ̂ where it stopped (a full run's last snapshot)
        rec.final_snapshot(t_last, final)
    summary = {
        "controller": ctrl.name,
        "seed": int(seed),
        "status": outcome.status,
        "message": outcome.message,
        "steps": outcome.steps,
        "t_end": outcome.t_end,
        "t_last_good": t_last,
        "loop": GENERIC if reason else FMU_COMPILED if fmu else FUSED,
        "loop_reason": reason,
        **rec.metrics(), **step_summary(rec.step_response),
        "theta_norm_final": _final_norm(final),
        "wall_s": wall,
        "compile_s": outcome.compile_s, "compiled": outcome.compiled,
        "steps_per_s": outcome.steps / wall if wall > 0 else float("inf"),
        "x0": None if s.x0 is None else s.x0.tolist(), "x0_source": s.x0_source,
        "reference": s.reference.summary(),
        "scenario": scenario.source,
    }
    if hasattr(ctrl, "clipped_summary"):
        summary.update(ctrl.clipped_summary())
    margins = getattr(getattr(ctrl, "inner", ctrl), "margins", None)    # a linear rival's, per channel
    if margins is not None:
        summary["margins"] = margins
    if hasattr(getattr(ctrl, "inner", ctrl), "model_error"):       # MRAC: x − xm, beside rms_e's x − xd
        summary.update(getattr(ctrl, "inner", ctrl).model_error())
    if hasattr(s.plant, "event_times"):
        summary["event_times"] = list(s.plant.event_times)
    return summary, rec, outcome, s


def _final_norm(sample) -> float:
    """``theta_norm_final``: ‖θ̂‖ of the θ̂ the controller holds at the end (for a run that ended early, of
    the one its final snapshot holds, :meth:`cosim.loop.observers.Recorder.final_snapshot`), computed here
    whatever loop ran.  The kernels' own norms sum θ̂ in an order the CPU's vector width decides (reassociated
    reductions, :data:`lbkan_fmu.jit.vector_kernel`), and a compiled loop leaves the controller numpy's:
    taken from θ̂ here, the fused, FMU and generic loops give the same number on every CPU."""
    if np.size(sample.theta):
        return float(np.linalg.norm(sample.theta))
    return float(sample.theta_norm)


def _last_sample_time(outcome: Outcome, rec: Recorder, r) -> float | None:
    """The time of the last sample kept: ``t0 + (steps − 1) h``, or where the plant ended the run when
    the state it reached is kept beside its last step (:func:`cosim.loop.master.ended_by_plant`)."""
    if rec.steps > outcome.steps:
        return outcome.t_end
    return r.t0 + (outcome.steps - 1) * r.step if outcome.steps else None


def write_results(out: Path, scenario: sc.Scenario, summary: dict, rec: Recorder) -> None:
    """The run folder ``out`` (:func:`cosim.storage.run_folder.write_run`) of a run and its Recorder
    (whose time series, when it streamed into ``out``, is assembled there)."""
    if rec.sink is not None:
        rec.sink.append(companion_arrays(rec), {})
        rec.sink.close()
        write_run(out, scenario, summary)
    else:
        write_run(out, scenario, summary, {**rec.arrays(), **companion_arrays(rec)}, rec.snapshots())


def run_folder(scenario: sc.Scenario, seed: int, out: Path, kind: str | None = None, progress=None) -> dict:
    """One run streamed into the run folder ``out``; return its summary (a child process's task).

    ``progress``: the shared double an FMU plant's run reports its time to (:mod:`cosim.run.isolate`)."""
    from cosim.storage.names import FMU_LOG, make_dir

    fmu = scenario.plant.kind in ("fmu", "ssp")
    observers = []
    if progress is not None and fmu:
        from cosim.run.isolate import ProgressObserver      # (multiprocessing: only for an FMU run's child)

        observers = [ProgressObserver(progress)]
    log_file = make_dir(out) / FMU_LOG if fmu else None
    summary, rec, _, s = execute(scenario, seed, kind=kind, observers=observers, log_file=log_file, out=out)
    write_strings(out, s.plant)
    write_results(out, scenario, summary, rec)
    return summary
