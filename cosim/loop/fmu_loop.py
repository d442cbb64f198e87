"""The closed loop over an FMU plant in compiled code: a compiled controller step and the FMU's own C functions.

Same algorithm and order of operations as :func:`cosim.loop.master.simulate`
with an :class:`plants.fmu.plant.FMUPlant`, a
controller with a compiled step (``kernel_arrays()``, :func:`lbkan_fmu.control_step.control_step`;
behind an input map and limits or not), a reference with ``kernel_params()`` (:mod:`cosim.loop.reference`), the
:class:`cosim.loop.observers.Recorder` and its companions (the law's ``v`` and
the clipped channels, the progress of a run's child process) — the kernels
are the very functions those objects call, and the FMU is called through
the addresses of its C functions (:mod:`plants.fmu.step_kernels`), in the
order the plant calls them.  :mod:`cosim.loop.fmu_fast` drives it (the
status policy, the events of model exchange, chunks, the stop flag);
``tests/test_fmu_compiled.py`` checks it against the generic loop, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import kernel, step_kernel
from lbkan_fmu.control_step import control_step
from lbkan_fmu.lyapunov import unpack

from cosim.loop.divergence import state_diverged
from cosim.loop.fused_inputs import ActuatedInputs, actuated_record, actuated_step
from cosim.loop.record_kernels import accumulate_step, first_marks, record_common, record_rows
from cosim.loop.reference import targets_into
from plants.disturbance import DisturbanceParams, disturbance_into, inject_into, seen
from plants.fmu.step_kernels import R_NWARN
from plants.ssp.system_kernels import any_measured_state, any_plant_step, any_read_drift

#: What :func:`fmu_loop` returns beside the steps: all done, a non-finite input, a state beyond the
#: limit (as :func:`cosim.loop.fused.fused_loop`), then an FMU status, a model-exchange event
#: (:mod:`plants.fmu.step_kernels`), the warning buffer full (the caller logs it and goes on).
DONE, BAD_INPUT, BAD_STATE, FMU_STATUS, HANDOVER, WARNINGS_FULL = 0, 1, 2, 3, 4, 5
#: Where a stop came from: the plant's step (the state ``x`` is not updated), the drift read.
IN_STEP, IN_DRIFT = 0, 1


class LoopExtras(NamedTuple):
    """The companions' arrays and the scratch of :func:`fmu_loop`.

    ``actuated`` (0/1) and ``ai`` (:class:`cosim.loop.fused_inputs.ActuatedInputs`: the map, the law's
    ``v``, the input applied ``u`` (n_u,), ``clipped``, ``counts`` and the InputsObserver's series; the
    identity map of :func:`~cosim.loop.fused_inputs.identity_inputs` when 0, its ``u`` the controller's:
    one compiled loop for both, the flag read at run time); ``progress`` (1,) the shared time of a child run (or (0,));
    ``y`` (n,) the FMU's states before the map, ``f`` (n,) the drift;
    ``warn`` (W, 2) the Warnings (call, t), ``irep`` (8,) int64, ``frep`` (4,)
    float64 (:mod:`plants.fmu.step_kernels`); ``max_warn`` the most Warnings a
    step can give (calls per step); ``dist`` the disturbance, ``binv`` (n_u, n) ``B⁻¹`` of its
    injection ``u + B⁻¹ d(t_k)`` ((0, 0): none), ``ud`` (n_u,) the inputs with it, ``dv`` (channels of d,)
    ``d(t_k)``; ``noise_key``, ``sigma`` (n,) ((0,): none) the measurement noise, ``xm`` (n,) what the
    controller sees.
    """

    actuated: int
    ai: ActuatedInputs
    progress: np.ndarray
    y: np.ndarray
    f: np.ndarray
    warn: np.ndarray
    irep: np.ndarray
    frep: np.ndarray
    max_warn: int
    dist: DisturbanceParams
    binv: np.ndarray
    ud: np.ndarray
    dv: np.ndarray
    noise_key: np.uint64
    sigma: np.ndarray
    xm: np.ndarray


@kernel
def fmu_loop(plan, ctrl, ex, x, t0, h, k_begin, k_end, n_steps, ref, rec, row_base, snap_base, limit):
    """Run steps ``k_begin … k_end − 1`` of ``n_steps``; return ``(k, code, where)``.

    Why a loop of its own: an FMU plant's step is C calls with statuses, warnings, events handed
    back to Python, the input map and a drift read that may fail, none of which the fused loop has.

    ``code`` (:data:`DONE` …): on :data:`DONE`, :data:`BAD_STATE` and
    :data:`WARNINGS_FULL` ``k`` steps are complete; on :data:`BAD_INPUT`,
    :data:`FMU_STATUS` and :data:`HANDOVER` step ``k`` was recorded and its
    plant step did not complete (``where``: :data:`IN_STEP` or, for a
    failed drift read, :data:`IN_DRIFT` before the sample was counted).

    Parameters
    ----------
    plan : plants.fmu.compiled.FMUKernelPlan or plants.ssp.system_kernels.SystemKernelPlan
        One FMU, or an SSP system of co-simulation FMUs.
    ctrl : lbkan_fmu.lyapunov.KernelState
    ex : LoopExtras
    x : ndarray, shape (n,)
        The measured state, advanced in place.
    t0, h : float
    k_begin, k_end, n_steps : int
    ref : cosim.loop.signals.ReferenceParams
    rec : cosim.loop.observers.RecorderArrays
    row_base, snap_base : int
        As for :func:`cosim.loop.fused.fused_loop`.
    limit : float
        ``[run] state_limit``.
    """
    marks = np.empty(2, np.int64)
    first_marks(rec, k_begin, marks)
    return _steps(plan, ctrl, ex, x, t0, h, k_begin, k_end, n_steps, ref, rec, row_base, snap_base, limit,
                  np.empty((4, x.shape[0])), marks)


@step_kernel
def _steps(plan, ctrl, ex, x, t0, h, k_begin, k_end, n_steps, ref, rec, row_base, snap_base, limit, vecs, marks):
    """The steps of :func:`fmu_loop` on its scratch (``vecs`` (4, n), the record's ``marks``), without
    reference counts (:data:`lbkan_fmu.jit.step_kernel`, as :func:`cosim.loop.fused.fused_loop`'s).

    A second-order controller (``Φ̂`` of n_q = n/2 entries) runs as in the fused loop: ``[qd; q̇d]``,
    ``[q̇d; q̈d]``, the record's ``e = q − qd``, ``r`` and the lower half of the drift outputs."""
    n = x.shape[0]
    e, er, xd, xd_dot = vecs[0], vecs[1], vecs[2], vecs[3]
    phi, every = ctrl.phi, rec.every
    kind, theta, state, ip, fp, wk, g, gains, ranges = unpack(ctrl)
    cs = (kind, theta, state, ip, fp, wk, g, gains, ranges)
    ai = ex.ai
    u, f, y = ai.u, ex.f, ex.y
    warn, irep, frep = ex.warn, ex.irep, ex.frep
    n_u = u.shape[0]
    nq = phi.shape[0]
    second = nq < n
    fo = n - nq if second else 0        # where the drift entries compared with Φ̂ start
    erq = er[:nq]                       # the recorded e (order 1: all of it)
    for k in range(k_begin, k_end):
        t = t0 + k * h
        targets_into(t, second, ref, xd, xd_dot)
        xc = seen(ex.noise_key, ex.sigma, k, x, ex.xm)
        if ex.actuated:
            tn = actuated_step(ai, cs, xc, xd, xd_dot, e, h, u, phi)
        else:
            tn = control_step(kind, xc, xd, xd_dot, theta, state, ip, fp, wk, g, e, gains, h, u, phi, ranges)
        # The Recorder's sample: its own e = x − xd (the update's e may have clipped channels zeroed).
        e2 = 0.0
        for i in range(nq):
            er[i] = x[i] - xd[i]
            e2 += er[i] * er[i]
        f2 = np.nan
        if plan.has_f:
            if any_read_drift(plan, f, warn, irep, frep):
                return k, FMU_STATUS, IN_DRIFT
            f2 = 0.0
            for i in range(nq):
                d = f[fo + i] - phi[i]
                f2 += d * d
        r = record_common(rec, marks, k, t, n_steps, row_base, snap_base, e2, f2, tn, theta, ranges)
        accumulate_step(rec.acc, rec.e_peak, rec.u_var, k, rec.k_steady, erq, u)
        if r >= 0:
            record_rows(rec, r, second, x, xd, er, phi, gains)
            if plan.has_f:
                for i in range(nq):
                    rec.f[r, i] = f[fo + i]
            for i in range(n_u):
                rec.u[r, i] = u[i]
            if rec.d.shape[0]:
                disturbance_into(ex.dist, t, ex.dv)
                for i in range(ex.dv.shape[0]):     # d's channels (an order-2 FMU's: its inputs)
                    rec.d[r, i] = ex.dv[i]
            if ex.actuated:       # the InputsObserver's rows (none without it: a search)
                actuated_record(ai, k // every)
        if ex.progress.shape[0]:
            ex.progress[0] = t
        usum = 0.0
        for i in range(n_u):
            usum += u[i]
        if not np.isfinite(usum):
            return k, BAD_INPUT, IN_STEP
        up = u
        if ex.binv.shape[0]:        # u_fmu = clip(B⁻¹ v + offset) + B⁻¹ d(t_k); the record keeps u
            inject_into(ex.dist, ex.binv, t, u, ex.dv, ex.ud)
            up = ex.ud
        s = any_plant_step(plan, t, h, up, y, warn, irep, frep)
        if s:
            return k, s, IN_STEP
        any_measured_state(plan, y, x)
        if state_diverged(x, limit):
            return k + 1, BAD_STATE, IN_STEP
        if irep[R_NWARN] + ex.max_warn > warn.shape[0]:
            return k + 1, WARNINGS_FULL, IN_STEP
    return k_end, DONE, IN_STEP
