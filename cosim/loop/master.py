"""The fixed-step co-simulation master (docs/method.md §5).

Each step ``k``: time ``t_k = t_0 + k h`` from the integer step count, the
reference at ``t_k``, the controller's input from the plant's outputs, the
observers see the sample (with the controller's declared
:class:`lbkan_fmu.protocol.Sample`), then the plant advances over ``[t_k, t_k + h]``
with ``u_k`` held.  The run ends *truncated* at the master's end time,
*terminated* when the plant ends it (:class:`PlantTerminated`; the last
sample and the state it reached kept: :func:`ended_by_plant`), *failed*
on a non-finite state or input (divergence), or *interrupted* by a signal
(:mod:`cosim.loop.stop`).  Plant errors propagate after
the observers have been told how far the run got.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.loop import stop
from lbkan_fmu.errors import PlantTerminated

TRUNCATED, TERMINATED, FAILED = "truncated", "terminated", "failed"


def bad_value(what: str, names, values, limit: float = math.inf) -> str:
    """``"state x2 = -1.4e+182 beyond state_limit 1e+09"`` or ``"input u1 is nan"`` for the first bad
    component of ``values`` (non-finite, or above ``limit`` in magnitude); ``""`` when none is."""
    for i, v in enumerate(np.asarray(values, dtype=float)):
        name = names[i] if i < len(names) else f"{what}[{i + 1}]"
        if not math.isfinite(v):
            return f"non-finite {what} {name} = {v}"
        if abs(v) > limit:
            return f"{what} {name} = {v:.4g} beyond state_limit {limit:g}"
    return ""


@dataclass(frozen=True)
class Outcome:
    """How a run ended: ``steps`` completed, the time reached, status and message.

    ``compile_s``: seconds spent before the first step compiling (or loading
    from the cache) the compiled loop, kept out of the run's wall time;
    ``compiled``: it was compiled, not loaded.
    """

    steps: int
    t_end: float
    status: str
    message: str = ""
    compile_s: float = 0.0
    compiled: bool = False


def simulate(plant, controller, reference, t0: float, h: float, n_steps: int, observers=(), x0=None,
             state_limit: float = math.inf, inject=None, measure=None) -> Outcome:
    """Run the closed loop for ``n_steps`` steps of ``h`` from ``t0``.

    Why a loop of its own: it takes any plant, controller, reference and observers as Python
    objects (the contracts of :mod:`plants` and :mod:`lbkan_fmu`), which no compiled loop can.

    Parameters
    ----------
    plant : plants.Plant
    controller : lbkan_fmu.Controller
        Reset here, before the first step.
    reference : callable
        ``reference(t) -> (xd, xd_dot)``.
    t0, h : float
    n_steps : int
    observers : sequence
    x0 : ndarray, shape (n,), optional
        Initial state passed to ``plant.reset``.
    state_limit : float
        The run fails when a state component's magnitude exceeds it (or is not finite).
    inject : callable, optional
        ``inject(t, u) -> what the plant gets`` (:class:`cosim.loop.noise.Injection`: an FMU's
        disturbance); the observers see ``u``.
    measure : callable, optional
        ``measure(k, y) -> what the controller sees`` (:class:`cosim.loop.noise.Measurement`);
        the observers see the true ``y``.

    Returns
    -------
    Outcome
    """
    y = plant.reset(x0)
    controller.reset()
    # ‖y‖² ≤ bound² is one product per step and implies every |y_i| ≤ bound;
    # only past it are the components looked at (limit² capped: no overflow to inf).
    bound2 = min(state_limit * state_limit, 1.7e308)
    k = 0
    outcome = kept = None
    # Looked up once: every step calls them.  np.dot, not @: the same ddot, without matmul's gufunc overhead.
    every, finite, total, dot = stop.CHECK_EVERY, math.isfinite, np.add.reduce, np.dot
    try:
        for k in range(n_steps):
            t = t0 + k * h
            if k % every == 0 and stop.requested():
                outcome = Outcome(k, t, stop.INTERRUPTED, f"stopped by {stop.signal_name()} at t={t:g}")
                break
            xd, xd_dot = reference(t)
            u = controller.step(t, y if measure is None else measure(k, y), xd, xd_dot)
            if observers:
                sample = controller.sample
                for obs in observers:
                    obs.observe(k, t, y, xd, u, sample)
            if not finite(total(u)):
                outcome = Outcome(k, t, FAILED, f"{bad_value('input', plant.input_names, u) or 'non-finite input sum'} at t={t:g}")
                break
            try:
                y = plant.step(t, h, u if inject is None else inject(t, u))
            except PlantTerminated as exc:
                outcome, kept = ended_by_plant(exc, k, t, n_steps, u, reference, controller.sample, observers)
                break
            if not dot(y, y) <= bound2 and (why := bad_value("state", plant.output_names, y, state_limit)):
                outcome = Outcome(k + 1, t0 + (k + 1) * h, FAILED, f"{why} at t={t0 + (k + 1) * h:g}")
                break
        else:
            outcome = Outcome(n_steps, t0 + n_steps * h, TRUNCATED)
    finally:
        if outcome is None:     # an exception: tell the observers how far we got
            outcome = Outcome(k, t0 + k * h, FAILED, "plant error")
        for obs in observers:
            obs.finish(outcome.steps if kept is None else kept, outcome.status)
    return outcome


def ended_by_plant(exc: PlantTerminated, k: int, t: float, n_steps: int, u, reference, sample, observers):
    """``(outcome, samples kept)`` of a run the plant ended in step ``k`` (from ``t``).

    The sample ``k`` (taken before the step) is kept; when the step advanced
    (``exc.t > t``) it counts as done, and the state the plant reached
    (``exc.state``, if it could tell it and it is finite) is given to the observers as the
    sample ``k + 1`` at ``exc.t``, with ``u`` as held over the step (unless that
    is past the run's last sample).
    """
    advanced = exc.t > t
    kept = k + 1
    state = getattr(exc, "state", None)
    if advanced and state is not None and k + 1 < n_steps and np.all(np.isfinite(state)):
        xd, _ = reference(exc.t)
        for obs in observers:
            obs.observe(k + 1, exc.t, state, xd, u, sample)
        kept = k + 2
    return Outcome(k + 1 if advanced else k, exc.t, TERMINATED, exc.reason), kept
