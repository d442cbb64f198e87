"""One step of an FMU plant in compiled code: the calls of :meth:`FMUPlant.step`, through C addresses.

The same calls, in the same order, with the same arguments as the generic
path (:meth:`plants.fmu.plant.FMUPlant._make_cs_step`, the model-exchange
solver of :mod:`plants.fmu.model_exchange`), on an
:class:`plants.fmu.compiled.FMUKernelPlan`; the same stage arithmetic, so
the numbers are the same bit for bit.  The status policy stays in Python:
every call's status is checked here, a Warning is noted in ``warn`` (the
call and the time, logged by the caller afterwards) and anything worse ends
the step with :data:`STOP_STATUS` and ``irep``/``frep`` telling the status, the
call (``plants.fmu.compiled.C_*``), whether it was ``doStep`` and the time the
generic path would report.  A model-exchange step with an event (the FMU asks
for event mode, or a time event falls inside a solver step) is handed back
(:data:`STOP_HANDOVER`, the substep in ``irep``) for the Python solver to
complete: events are its business.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import inline_kernel
from plants.fmu.ccall import (COMPLETED, DO_STEP, GET_DERIVATIVES, GET_REAL, SET_STATES, SET_TIME, SET_U, WARNING,
                              ccall, completed_step, do_step, reals_io)
from plants.fmu.compiled import C_COMPLETED, C_DO_STEP, C_GET_DER, C_GET_F, C_GET_Y, C_SET_STATES, C_SET_TIME, C_SET_U
from plants.rk4 import euler_update, rk4_stepper

#: Why a step stopped: a status worse than Warning, an event for the Python solver.
STOP_STATUS, STOP_HANDOVER = 3, 4
#: Slots of ``irep`` (int64) and ``frep`` (float64).
R_STATUS, R_CALL, R_FROM_STEP, R_NWARN, R_SUB, R_AFTER = range(6)
R_T = 0


@inline_kernel
def checked(s, call, t, from_step, warn, irep, frep):
    """0 when the call may go on (OK, or a Warning noted in ``warn``); else the status, reported."""
    if s == 0:
        return 0
    if s == WARNING:
        n = irep[R_NWARN]
        if n < warn.shape[0]:
            warn[n, 0] = call
            warn[n, 1] = t
        irep[R_NWARN] = n + 1
        return 0
    irep[R_STATUS] = s
    irep[R_CALL] = call
    irep[R_FROM_STEP] = from_step
    frep[R_T] = t
    return s


@inline_kernel
def read_reals_at(p, c, fn, vr, nvr, buf_addr, nval, buf, idx, out, call, t, warn, irep, frep):
    """:func:`read_reals` of component ``c`` through the address table ``fn`` (7,) (``p``'s buffers)."""
    if checked(reals_io(p.fmi3, fn[GET_REAL], c, vr, nvr, buf_addr, nval), call, t, 0, warn, irep, frep):
        return STOP_STATUS
    for i in range(out.shape[0]):
        out[i] = buf[idx[i]]
    return 0


@inline_kernel
def read_reals(p, vr, nvr, buf_addr, nval, buf, idx, out, call, t, warn, irep, frep):
    """Get a Float64 selection into ``out`` (gathered by ``idx``); 0 or :data:`STOP_STATUS`."""
    return read_reals_at(p, p.c, p.fn, vr, nvr, buf_addr, nval, buf, idx, out, call, t, warn, irep, frep)


@inline_kernel
def read_drift(p, f, warn, irep, frep):
    """The drift outputs into ``f`` (shape (n,)), mapped ``f_x = S f_y``; 0 or :data:`STOP_STATUS`."""
    return read_drift_at(p, p.c, p.fn, f, warn, irep, frep)


@inline_kernel
def read_drift_at(p, c, fn, f, warn, irep, frep):
    """:func:`read_drift` of component ``c`` through the address table ``fn`` (a lane of a search block)."""
    s = read_reals_at(p, c, fn, p.f_vr, p.f_nvr, p.f_addr, p.f_nval, p.f_buf, p.f_idx, f, C_GET_F, np.nan, warn,
                      irep, frep)
    if s:
        return s
    if p.mapped:
        for i in range(f.shape[0]):
            f[i] = f[i] * p.scale[i]
    return 0


@inline_kernel
def measured_state(p, y, x):
    """``x = S y + o`` (shape (n,)), the state map of the FMU's outputs ``y``; ``x = y`` when unmapped.

    The product is rounded before the sum, as :func:`plants.fmu.state_map.mapped_step` (NumPy) rounds it.
    """
    if p.mapped:
        for i in range(x.shape[0]):
            x[i] = y[i] * p.scale[i]
            x[i] = x[i] + p.offset[i]
    else:
        for i in range(x.shape[0]):
            x[i] = y[i]


@inline_kernel
def rhs(p, t, state_addr, k_addr, warn, irep, frep):
    """One derivative evaluation: ``setTime(t)``, ``setContinuousStates``, ``getDerivatives``; 0 or the status."""
    c, fn, nx = p.c, p.fn, p.nx
    if checked(ccall(fn[SET_TIME], (c, t)), C_SET_TIME, t, 0, warn, irep, frep):
        return 1
    if checked(ccall(fn[SET_STATES], (c, state_addr, nx)), C_SET_STATES, t, 0, warn, irep, frep):
        return 1
    return checked(ccall(fn[GET_DERIVATIVES], (c, k_addr, nx)), C_GET_DER, t, 0, warn, irep, frep)


@inline_kernel
def _stage_rhs(ctx, j, t, xs, k):
    """The derivative of the RK4 step (:func:`plants.rk4.rk4_stepper`): :func:`rhs` at ``p.xs`` into ``p.k{j+1}``.

    ``ctx = (p, warn, irep, frep)``; the stage's arrays are named by their addresses in ``p.addr``."""
    p, warn, irep, frep = ctx
    a = p.addr
    return rhs(p, t, a[1], a[2 + j], warn, irep, frep)


_rk4_step = rk4_stepper(_stage_rhs)


@inline_kernel
def solver_step(p, ts, hs, warn, irep, frep):
    """One RK4 (or Euler) solver step of ``p.x`` over ``[ts, ts + hs]``, as the Python solver takes it."""
    a = p.addr
    if rhs(p, ts, a[0], a[2], warn, irep, frep):
        return 1
    if not p.rk4:
        euler_update(p.x, hs, p.k1)
        return 0
    return _rk4_step((p, warn, irep, frep), ts, hs, p.x, p.xs, p.k1, p.k2, p.k3, p.k4)


@inline_kernel
def me_advance(p, t, h, first, warn, irep, frep):
    """Solver steps ``first … n_sub − 1`` of the communication step from ``t``; 0, or why it stopped.

    Each one as :meth:`ModelExchange._advance` takes a step without events:
    the substep, ``setTime``/``setContinuousStates`` at its end and
    ``completedIntegratorStep``.
    """
    c, fn, flags = p.c, p.fn, p.flags
    hs = h / p.n_sub
    for i in range(first, p.n_sub):
        ts = t + i * hs         # from the index, never accumulated
        te = ts + hs
        slack = 1e-9 * hs
        if p.next_event[0] < te - slack:        # a time event inside: the Python solver cuts the step there
            irep[R_SUB] = i
            irep[R_AFTER] = 0
            return STOP_HANDOVER
        if solver_step(p, ts, hs, warn, irep, frep):
            return STOP_STATUS
        if checked(ccall(fn[SET_TIME], (c, te)), C_SET_TIME, te, 0, warn, irep, frep):
            return STOP_STATUS
        if checked(ccall(fn[SET_STATES], (c, p.addr[0], p.nx)), C_SET_STATES, te, 0, warn, irep, frep):
            return STOP_STATUS
        if checked(completed_step(fn[COMPLETED], c, flags, p.flags_addr), C_COMPLETED, te, 0, warn, irep, frep):
            return STOP_STATUS
        if flags[4] != 0 or flags[3] != 0 or te + slack >= p.next_event[0]:
            # terminate, or event mode: the Python solver handles it at te and completes the step
            irep[R_SUB] = i
            irep[R_AFTER] = 1
            frep[R_T] = te
            return STOP_HANDOVER
    return 0


@inline_kernel
def me_outputs(p, y, warn, irep, frep):
    """The measured states after a solver step: taken from x, or read from the FMU (``t`` unknown: NaN)."""
    if p.me_idx.shape[0]:
        for i in range(y.shape[0]):
            y[i] = p.x[p.me_idx[i]]
        return 0
    return read_reals(p, p.y_vr, p.y_nvr, p.y_addr, p.y_nval, p.y_buf, p.y_idx, y, C_GET_Y, np.nan, warn, irep, frep)


@inline_kernel
def set_inputs(p, c, fn, t, u, warn, irep, frep):
    """``u`` into the FMU's inputs (``fmi2SetReal``/``fmi3SetFloat64`` on component ``c``); 0 or the status."""
    for i in range(u.shape[0]):
        p.u_buf[i] = u[i]
    return checked(reals_io(p.fmi3, fn[SET_U], c, p.u_vr, p.u_nvr, p.u_addr, p.u_nval), C_SET_U, t, 0, warn, irep,
                   frep)


@inline_kernel
def cs_step(p, c, fn, last_addr, t, h, u, y, warn, irep, frep):
    """The co-simulation step of :func:`plant_step` on component ``c`` through the address table ``fn`` (7,)
    and FMI 3.0's ``lastSuccessfulTime`` at ``last_addr``, with ``p``'s value references and buffers (the
    same calls for a lane of a search block, whose instances share one plan)."""
    if set_inputs(p, c, fn, t, u, warn, irep, frep):
        return STOP_STATUS
    s = do_step(p.fmi3, fn[DO_STEP], c, t, h, p.flags, p.flags_addr, last_addr)
    if checked(s, C_DO_STEP, t, 1, warn, irep, frep):
        return STOP_STATUS
    return read_reals_at(p, c, fn, p.y_vr, p.y_nvr, p.y_addr, p.y_nval, p.y_buf, p.y_idx, y, C_GET_Y, t + h, warn,
                         irep, frep)


@inline_kernel
def plant_step(p, t, h, u, y, warn, irep, frep):
    """:meth:`FMUPlant.step` from ``t`` to ``t + h`` with ``u`` held; the states into ``y``; 0 or why it stopped.

    ``y`` are the FMU's own states (before the state map).
    """
    if not p.me:
        return cs_step(p, p.c, p.fn, p.last_addr, t, h, u, y, warn, irep, frep)
    if set_inputs(p, p.c, p.fn, t, u, warn, irep, frep):
        return STOP_STATUS
    s = me_advance(p, t, h, 0, warn, irep, frep)
    if s:
        return s
    return me_outputs(p, y, warn, irep, frep)
