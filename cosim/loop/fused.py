"""Compiled fast path: the master loop fused with the built-in plant and a Lyapunov controller.

Same algorithm and order of operations as :func:`cosim.loop.master.simulate` with a
:class:`plants.FourStatePlant` (or, with a second-order controller, a :class:`plants.linear.LinearPlant`
or :class:`plants.arm.ArmPlant`), a :class:`lbkan_fmu.controller.LyapunovController` (for the
second-order law also behind an input map, :mod:`cosim.loop.fused_inputs`),
a reference with ``kernel_params()`` (:mod:`cosim.loop.reference`) and a :class:`cosim.loop.observers.Recorder` —
the kernels are the very functions those objects call — but with no Python
between steps.  ``tests/test_fastpath.py`` checks that both give the same
numbers.  :func:`try_fused` runs it when the objects allow and returns
``None`` otherwise, so the caller falls back to the generic master.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import inline_kernel, kernel, step_kernel

from cosim.loop import stop
from cosim.loop.master import FAILED, TRUNCATED, Outcome, bad_value
from cosim.loop.divergence import state_diverged
from cosim.loop.observers import Recorder
from cosim.loop.record_kernels import accumulate_step, first_marks, record_common, record_rows
from cosim.loop.fused_inputs import actuated_inputs, applied, direct_inputs, inputs_record, inputs_step
from cosim.loop.fused_plants import plant_advance, plant_drift, plant_scratch
from cosim.loop.reference import targets_into
from lbkan_fmu.lyapunov import unpack
from plants.disturbance import disturbance_into, seen
from cosim.loop.inputs import InputsObserver
from lbkan_fmu.actuation_kernels import ActuatedController
from plants.four_state import FourStatePlant


def plants_taken(second: bool) -> tuple[type, ...]:
    """The plants of the fused loop (:mod:`cosim.loop.fused_plants`): the four-state plant for any law,
    for the second-order law the built-in linear plant and the arm too (imported only then)."""
    if not second:
        return (FourStatePlant,)
    from plants.arm import ArmPlant
    from plants.linear import LinearPlant

    return FourStatePlant, LinearPlant, ArmPlant


class MeasureParams(NamedTuple):
    """Measurement noise of a compiled loop: ``key`` (uint64) and ``sigma`` (n,), or (0,) for none."""

    key: np.uint64
    sigma: np.ndarray


def measure_params(measure) -> MeasureParams:
    """The :class:`MeasureParams` of a :class:`cosim.loop.noise.Measurement` (or None: no noise)."""
    if measure is None:
        return MeasureParams(np.uint64(0), np.zeros(0))
    return MeasureParams(measure.key, measure.sigma)


@kernel
def fused_loop(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai):
    """Run steps ``k_begin … k_end − 1`` of ``n_steps``; return ``(steps completed, code)``.

    Why a loop of its own: the built-in plant's step is a compiled function of the state, so
    plant, controller and recorder compile into one loop with no call out of it.

    ``code``: 0 all good, 1 a non-finite input (``u`` of the last step), 2 a
    state non-finite or beyond ``limit`` in magnitude (left in ``x``).

    One chunk of a run: the state lives in the arrays, so chunks run one after
    the other give the very numbers of one call over ``0 … n_steps − 1``.
    Step ``k``'s row goes to ``k // every − row_base`` of the recorder's
    arrays, its snapshot (if any) to ``k // snapshot_every − snap_base`` (the
    last step's, when it is not a regular one, to the last slot).

    Parameters
    ----------
    ctrl : lbkan_fmu.lyapunov.KernelState
        The controller's arrays (``theta``, ``state``, ``phi``, ``ranges`` updated in place).
    x : ndarray, shape (n,)
        The plant state, advanced in place.
    t0, h : float
    k_begin, k_end, n_steps : int
    ref : cosim.loop.signals.ReferenceParams
    pp : plants.four_state.PlantParams
    rec : cosim.loop.observers.RecorderArrays
        Filled in place.
    row_base, snap_base : int
        Index of the first row and snapshot the arrays hold (0 for a whole run in memory).
    limit : float
        ``[run] state_limit``.
    meas : MeasureParams
        The controller sees ``x + σ w_k`` (:func:`plants.disturbance.measured_into`); the
        recorded ``x``, ``e`` are the true ones.
    ai : cosim.loop.fused_inputs.DirectInputs or cosim.loop.fused_inputs.ActuatedInputs
        No input map, or the map and limits inside the controller's step (:mod:`cosim.loop.fused_inputs`:
        chosen at compile time, so the loop without a map is what it was).
    """
    return _loop(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai)


@kernel
def fused_loop_mechanical(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas,
                          ai):
    """:func:`fused_loop` for the built-in linear plant and the arm (:func:`loop_for`).

    The same loop in a dispatcher of its own, so in a cache index of its own: numba's index of a
    kernel holds every signature compiled for it, and loading the index unpickles them all, which
    imports the modules their records are defined in.  One dispatcher for every plant made the
    paper run import the linear plant and the arm (with :mod:`fmus.models`, 4-9 ms of its start)
    once an arm scenario had been run.
    """
    return _loop(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai)


def loop_for(plant):
    """The compiled loop for ``plant``: :func:`fused_loop` for the four-state plant, else
    :func:`fused_loop_mechanical`."""
    return fused_loop if isinstance(plant, FourStatePlant) else fused_loop_mechanical


@inline_kernel
def _loop(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai):
    """The body of :func:`fused_loop`: its scratch, then :func:`_steps`."""
    n = x.shape[0]
    work, pt = plant_scratch(pp, n)
    marks = np.empty(2, np.int64)
    first_marks(rec, k_begin, marks)
    vecs = np.empty((8, n))
    return _steps(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai,
                  vecs, applied(ai, vecs[1]), work, pt, marks)


@step_kernel
def _steps(ctrl, x, t0, h, k_begin, k_end, n_steps, ref, pp, rec, row_base, snap_base, limit, meas, ai, vecs,
           u, work, pt, marks):
    """The steps of :func:`fused_loop` on its scratch (``vecs`` (8, n), the input ``u`` (:func:`applied`:
    ``vecs[1]`` or the input map's), the plant's ``work``, ``pt``, the record's ``marks``): a function without reference counts (:data:`lbkan_fmu.jit.step_kernel`), which
    cannot make arrays, so the shell above makes them.

    A second-order controller (``Φ̂`` of n_q = n/2 entries, ``x = [q; q̇]``) gets ``[qd; q̇d]``,
    ``[q̇d; q̈d]`` and n_q inputs; its ``e`` holds ``[e; r]``; the record takes ``e = q − qd``, ``r``
    and the lower half of the drift (:class:`cosim.loop.observers.Recorder`).  ``u`` is the input the
    plant gets: behind an input map (``ai``) the mapped, clipped one, the law's ``v`` in ``ai``.
    """
    n = x.shape[0]
    e, f, xd, xd_dot = vecs[0], vecs[2], vecs[3], vecs[4]
    xm, dv = vecs[5], vecs[7]
    noisy = meas.sigma.shape[0] > 0
    # the recorded e: the true x − xd apart (under noise, as the Recorder's), else the controller's own e
    er = vecs[6] if noisy else e
    phi = ctrl.phi
    nq = phi.shape[0]
    second = nq < n
    fo = n - nq if second else 0        # where f's entries compared with Φ̂ start
    # The law's n_q inputs and the recorded e's n_q channels (order 1: all of u, er): one call site each
    # below, so each kernel is inlined once (numba's inliner, inlining a branching function twice,
    # warns of its own IR: numba issue 9489).
    uq, erq = u[:nq], er[:nq]
    # The record's arrays taken out once: read from the tuple inside the loop they cost ~7 % of a step.
    kind, theta, state, ip, fp, wk, g, gains, ranges = unpack(ctrl)
    cs = (kind, theta, state, ip, fp, wk, g, gains, ranges)
    for k in range(k_begin, k_end):
        t = t0 + k * h
        targets_into(t, second, ref, xd, xd_dot)
        xc = seen(meas.key, meas.sigma, k, x, xm)
        tn = inputs_step(ai, cs, xc, xd, xd_dot, e, h, uq, phi)
        if noisy:       # the recorded e is the true x − xd, as the Recorder's
            for i in range(nq):
                er[i] = x[i] - xd[i]
        plant_drift(pp, x, f)
        e2 = 0.0
        f2 = 0.0
        usum = 0.0
        for i in range(nq):
            e2 += er[i] * er[i]
            d = f[fo + i] - phi[i]
            f2 += d * d
            usum += u[i]
        r = record_common(rec, marks, k, t, n_steps, row_base, snap_base, e2, f2, tn, theta, ranges)
        accumulate_step(rec.acc, rec.e_peak, rec.u_var, k, rec.k_steady, erq, uq)
        if r >= 0:
            record_rows(rec, r, second, x, xd, er, phi, gains)
            for i in range(nq):
                rec.u[r, i] = u[i]
                rec.f[r, i] = f[fo + i]
            inputs_record(ai, k // rec.every)
            if rec.d.shape[0]:
                disturbance_into(pp.dist, t, dv)
                for i in range(n):
                    rec.d[r, i] = dv[i]
        if not np.isfinite(usum):
            return k, 1
        # f(x_k) is the first stage's drift: computed once, for the cost and the step.
        plant_advance(t, h, x, uq, f, pp, work, pt)
        if state_diverged(x, limit):
            return k + 1, 2
    return k_end, 0


def fused_unfit(plant, controller, reference, observers) -> str:
    """Why the objects cannot take :func:`fused_loop` (``""`` when they can).

    ``observers``: the Recorder, and the :class:`~cosim.loop.inputs.InputsObserver` of a controller
    behind an input map.  A map (:class:`~lbkan_fmu.actuation_kernels.ActuatedController`) is taken
    for the second-order law, which maps and clips inside its step; a first-order one keeps the
    generic loop.
    """
    inner = controller.inner if isinstance(controller, ActuatedController) else controller
    second = getattr(inner, "order", 1) == 2
    if inner is not controller and not (second and controller.limits_inside):
        return "input map or actuator limits ([plant] u_min, u_max, input_*): applied by the generic loop"
    if type(plant) not in plants_taken(second):
        return (f"plant {type(plant).__name__} is not the built-in four_state plant"
                + (" or, for order 2, the built-in linear plant or arm" if second else ""))
    if not callable(getattr(inner, "kernel_arrays", None)):
        return f"controller {type(inner).__name__} has no compiled step (kernel_arrays)"
    if not hasattr(reference, "kernel_params"):
        return f"reference {type(reference).__name__} has no compiled form (kernel_params)"
    if not (observers and type(observers[0]) is Recorder
            and all(type(o) is InputsObserver and o.controller is controller for o in observers[1:])):
        return "observers other than the one Recorder"
    if not observers[0].has_drift:
        return "the Recorder has no drift"
    return ""


def try_fused(plant, controller, reference, t0: float, h: float, n_steps: int, observers, x0=None,
              state_limit: float = np.inf, measure=None):
    """Run the fused loop if the objects are the built-in kinds (:func:`fused_unfit`); else return ``None``.

    Resets the plant and the controller like :func:`cosim.loop.master.simulate`
    and leaves them in the state the generic loop would (``θ̂``, ``x``; behind an input map its
    ``v``, ``u``, clipped counts); every observer is finished.
    """
    if fused_unfit(plant, controller, reference, observers):
        return None
    rec = observers[0]
    x = plant.reset(x0)
    controller.reset()
    outer, mapped = controller, isinstance(controller, ActuatedController)
    ai = actuated_inputs(controller, observers) if mapped else direct_inputs()
    controller = controller.inner if mapped else controller
    ctrl, ref, arrays = controller.kernel_arrays(), reference.kernel_params(), rec.kernel_arrays()
    meas = measure_params(measure)
    steps, diverged, n_steps = 0, 0, int(n_steps)
    # Zero steps: numba compiles (or loads) the loop for these argument types
    # here, so that the caller can keep that time out of the run's.
    loop = loop_for(plant)
    misses, start = _cache_misses(loop), time.perf_counter()
    loop(ctrl, x, float(t0), float(h), 0, 0, n_steps, ref, plant.params, arrays, 0, 0, float(state_limit), meas, ai)
    compile_s, compiled = time.perf_counter() - start, _cache_misses(loop) > misses
    # Chunks of the recorder's size (streamed to disk) or of CHUNK_STEPS: between
    # two, the rows are flushed and the stop flag is read.
    chunk = min(rec.chunk_steps, stop.CHUNK_STEPS) if rec.sink is None else rec.chunk_steps
    while steps < n_steps and not diverged and not stop.requested():
        steps, diverged = loop(ctrl, x, float(t0), float(h), steps, min(n_steps, steps + chunk), n_steps, ref,
                               plant.params, arrays, rec.row_base, rec.snap_base, float(state_limit), meas, ai)
        if steps < n_steps and not diverged:
            rec.flush(steps)
    plant.set_x(x)
    controller.sync_after_kernel()
    t_end = t0 + steps * h
    if diverged:
        bad = bad_value("state", plant.output_names, x, state_limit) if diverged == 2 else "non-finite input"
        status, message = FAILED, f"{bad} at t={t_end:g}"
    elif steps < n_steps:
        status, message = stop.INTERRUPTED, f"stopped by {stop.signal_name()} at t={t_end:g}"
    else:
        status, message = TRUNCATED, ""
    outcome = Outcome(steps, t_end, status, message, compile_s, compiled)
    if mapped:
        outer.v = ai.v
    for obs in observers:
        obs.finish(outcome.steps, outcome.status)
    return outcome


def _cache_misses(loop) -> int:
    """Compilations of ``loop`` (:func:`fused_loop` or its twin) so far (numba counts a cache miss per compile)."""
    stats = getattr(loop, "stats", None)
    return sum(stats.cache_misses.values()) if stats is not None else 0
