"""Running :func:`cosim.loop.fmu_loop.fmu_loop`: which runs fit it, the status policy, events, chunks.

:func:`fmu_unfit` says why a run needs the generic master; :func:`try_fmu_compiled`
runs the compiled loop in chunks (the recorder's rows flushed, the stop flag
read between two) and turns what the kernel reports into the generic loop's
outcomes, through the plant's own status policy
(:meth:`plants.fmu.status.StatusPolicy.kernel_status`): the same exceptions,
messages and times.  A Warning is logged after the kernel returns (its calls
and times are noted in order, the buffer emptied before it can overflow). A
model-exchange step with an event is completed by the plant's Python solver,
and the compiled loop goes on from the next step.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from cosim.loop import stop
from cosim.loop.fused_inputs import actuated_inputs, identity_inputs
from cosim.loop.fmu_loop import (BAD_INPUT, BAD_STATE, FMU_STATUS, HANDOVER, IN_DRIFT, LoopExtras, fmu_loop)
from cosim.loop.inputs import InputsObserver
from cosim.loop.master import FAILED, TERMINATED, TRUNCATED, Outcome, bad_value, ended_by_plant
from cosim.loop.observers import Recorder
from lbkan_fmu.actuation_kernels import ActuatedController
from lbkan_fmu.errors import PlantTerminated, RunError
from plants.disturbance import disturbance_params
from plants.fmu.compiled import C_COMPLETED
from plants.fmu.plant import FMUPlant
from plants.ssp.system import SSPPlant
from plants.fmu.step_kernels import R_AFTER, R_CALL, R_FROM_STEP, R_NWARN, R_STATUS, R_SUB, R_T

#: Warnings noted per kernel call before it returns to have them logged (at least four steps' worth).
WARN_CAPACITY = 256

_log = logging.getLogger("cosim.run.runner")     # the runner's: where the fused loop's fallbacks are said


def _inner(controller):
    return controller.inner if isinstance(controller, ActuatedController) else controller


def _progress(obs):
    """The shared time (an ndarray (1,)) of a child run's progress observer (``compiled_time``), else None."""
    return getattr(obs, "compiled_time", None)


def fmu_reason(plant, controller, reference, observers) -> str:
    """Why the objects need the generic loop (``""`` when they fit :func:`try_fmu_compiled`).

    Logged as a warning when the controller and the reference would have fitted
    (the FMU's features or extra observers stand in the way), like the fused
    loop's caller does; an expected fallback (the LQR, observe-only) is not.
    """
    reason, say = fmu_unfit(plant, controller, reference, observers)
    if say:
        _log.warning("%s on FMU %s: generic loop, not the compiled one: %s", getattr(controller, "name", "?"),
                     plant.path.name, reason)
    return reason


def fmu_unfit(plant, controller, reference, observers) -> tuple[str, bool]:
    """``(why the objects need the generic loop, whether to say so)``; ``("", False)`` when they fit.

    An expected fallback (a controller without a compiled step, another reference)
    is not said; one due to the FMU's features or the observers is (the
    controller and the reference would have fitted).
    """
    if not isinstance(plant, (FMUPlant, SSPPlant)):
        return f"plant {type(plant).__name__} is not an FMU or an SSP system of FMUs", False
    inner = _inner(controller)
    if not callable(getattr(inner, "kernel_arrays", None)) or (inner is not controller and not controller.limits_inside):
        return f"controller {type(inner).__name__} has no compiled step (kernel_arrays)", False
    if not hasattr(reference, "kernel_params"):
        return f"reference {type(reference).__name__} has no compiled form (kernel_params)", False
    why = plant.compiled_unfit()
    if why:
        return why, True
    if not observers or type(observers[0]) is not Recorder:
        return "observers without the Recorder first", True
    for obs in observers[1:]:
        if not (_progress(obs) is not None or (type(obs) is InputsObserver and obs.controller is controller)):
            return f"extra observers ({type(obs).__name__})", True
    return "", False


def _extras(plant, controller, observers, n: int, inject=None, measure=None) -> LoopExtras:
    actuated = isinstance(controller, ActuatedController)
    ai = actuated_inputs(controller, observers) if actuated else identity_inputs(controller.u)
    u = ai.u
    cell = next((_progress(o) for o in observers if _progress(o) is not None), None)
    progress = np.zeros(0) if cell is None else cell
    max_warn = plant.kernel_calls()
    warn = np.zeros((max(WARN_CAPACITY, 2 * max_warn), 2))
    dist = inject.dist if inject is not None else observers[0].disturbance
    dist = dist if dist is not None else disturbance_params("none", n)
    binv = inject.binv if inject is not None else np.zeros((0, 0))
    key, sigma = (measure.key, measure.sigma) if measure is not None else (np.uint64(0), np.zeros(0))
    return LoopExtras(int(actuated), ai, progress, np.empty(n), np.empty(n),
                      warn, np.zeros(8, np.int64), np.zeros(4), max_warn, dist, binv, np.zeros(len(u)),
                      np.zeros(dist.level.shape[0]), key, sigma, np.zeros(n))


def try_fmu_compiled(plant, controller, reference, t0: float, h: float, n_steps: int, observers, x0=None,
                     state_limit: float = math.inf, inject=None, measure=None):
    """Run the compiled FMU loop if the objects fit (:func:`fmu_unfit`); else return ``None``.

    Resets the plant and the controller like :func:`cosim.loop.master.simulate`.
    An FMI Error or Fatal (:class:`~lbkan_fmu.errors.RunError`) gives a failed
    outcome with its message, as the runner makes of the generic loop's; the
    observers are told how far the run got in every case.
    """
    if fmu_unfit(plant, controller, reference, observers)[0]:
        return None
    rec = observers[0]
    x = np.array(plant.reset(x0), dtype=float)
    controller.reset()
    inner = _inner(controller)
    ctrl, ref, arrays = inner.kernel_arrays(), reference.kernel_params(), rec.kernel_arrays()
    cf = plant.kernel_plan()
    plan, ex = cf.plan, _extras(plant, controller, observers, x.size, inject, measure)
    n_steps, t0, h, limit = int(n_steps), float(t0), float(h), float(state_limit)
    misses, start = _cache_misses(), time.perf_counter()
    fmu_loop(plan, ctrl, ex, x, t0, h, 0, 0, n_steps, ref, arrays, 0, 0, limit)   # compile or load, untimed
    compile_s, compiled = time.perf_counter() - start, _cache_misses() > misses
    chunk = min(rec.chunk_steps, stop.CHUNK_STEPS) if rec.sink is None else rec.chunk_steps
    steps, base, outcome, ended, kept = 0, 0, None, None, None
    try:
        while outcome is None and steps < n_steps:
            if stop.requested():
                t = t0 + steps * h
                outcome = Outcome(steps, t, stop.INTERRUPTED, f"stopped by {stop.signal_name()} at t={t:g}")
                break
            end = min(n_steps, base + chunk)
            k, code, where = fmu_loop(plan, ctrl, ex, x, t0, h, steps, end, n_steps, ref, arrays, rec.row_base,
                                      rec.snap_base, limit)
            _log_warnings(plant, cf.names, ex)
            steps = k
            if code == BAD_INPUT:
                t = t0 + k * h
                outcome = Outcome(k, t, FAILED, f"{bad_value('input', plant.input_names, ex.ai.u) or 'non-finite input sum'}"
                                                f" at t={t:g}")
            elif code == BAD_STATE:
                outcome = _bad_state(plant, x, k, t0, h, limit)
            elif code == FMU_STATUS and where == IN_DRIFT:
                _status(plant, cf.names, ex)    # raised from the Recorder in the generic loop: not caught there
            elif code == FMU_STATUS or code == HANDOVER:
                try:
                    if code == FMU_STATUS:
                        _status(plant, cf.names, ex)
                    _complete_me_step(plant, cf.names, plan, ex, x, t0 + k * h, h)
                except PlantTerminated as exc:
                    ended = (exc, k, t0 + k * h)        # recorded in the finally block, after the sync
                    outcome = Outcome(k, exc.t, TERMINATED, exc.reason)
                    break
                steps = k + 1
                if _beyond(x, limit):
                    outcome = _bad_state(plant, x, steps, t0, h, limit)
            if outcome is None and steps == end and steps < n_steps:
                rec.flush(steps)
                base = steps
        if outcome is None:
            outcome = Outcome(n_steps, t0 + n_steps * h, TRUNCATED)
    except RunError as exc:
        outcome = Outcome(steps, t0 + steps * h, FAILED, str(exc))
    finally:
        inner.sync_after_kernel()
        if inner is not controller:
            controller.v = ex.ai.v
        if outcome is None:     # an exception: tell the observers how far we got
            outcome = Outcome(steps, t0 + steps * h, FAILED, "plant error")
        elif ended is not None:     # as the generic loop: the step's sample and the state reached kept
            outcome, kept = ended_by_plant(*ended, n_steps, ex.ai.u, reference, controller.sample, observers)
        outcome = Outcome(outcome.steps, outcome.t_end, outcome.status, outcome.message, compile_s, compiled)
        for obs in observers:
            obs.finish(outcome.steps if kept is None else kept, outcome.status)
    return outcome


def _beyond(x, limit) -> bool:
    return not np.all(np.abs(x) <= limit)


def _bad_state(plant, x, steps, t0, h, limit) -> Outcome:
    t = t0 + steps * h
    return Outcome(steps, t, FAILED, f"{bad_value('state', plant.output_names, x, limit)} at t={t:g}")


def _log_warnings(plant, names, ex) -> None:
    """The Warnings the kernel noted, logged as the generic loop logs them, in order; the buffer emptied."""
    plant.kernel_warnings(names, ex.warn, int(ex.irep[R_NWARN]))
    ex.irep[R_NWARN] = 0


def _status(plant, names, ex) -> None:
    """The status policy on the status the kernel stopped at (raises, as in the generic loop)."""
    irep = ex.irep
    plant.kernel_status(names, irep[R_STATUS], irep[R_CALL], ex.frep[R_T], irep[R_FROM_STEP])


def _complete_me_step(plant, names, plan, ex, x, t, h) -> None:
    """A model-exchange step the kernel handed over at an event: the plant's own solver completes it.

    After the solver step ``R_SUB``: terminate or handle the event as
    :meth:`ModelExchange.advance` does, then the remaining solver steps;
    before it (a time event inside): from that solver step on.  ``x`` gets the
    mapped states.
    """
    me, irep = plant.solver, ex.irep
    first = int(irep[R_SUB])
    if irep[R_AFTER]:
        te = float(ex.frep[R_T])
        if plan.flags[4]:
            plant.terminated(te, f"{names[C_COMPLETED]} asked to terminate at t={te:g}")
        me.check(me.ops.enter_event_mode(), "enter_event_mode", te)
        me.event_iteration(te)
        first += 1
    hs = h / plant.n_substeps
    for i in range(first, plant.n_substeps):
        me.advance(me.substep, t + i * hs, hs)
    y = me.outputs() if me.idx is None else np.take(me.v["x"], me.idx, out=me.y)
    if plan.mapped:
        np.multiply(y, plan.scale, out=x)
        np.add(x, plan.offset, out=x)
    else:
        x[:] = y
    plan.next_event[0] = me.next_event


def _cache_misses() -> int:
    stats = getattr(fmu_loop, "stats", None)
    return sum(stats.cache_misses.values()) if stats is not None else 0
