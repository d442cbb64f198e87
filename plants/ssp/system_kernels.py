"""An SSP system of co-simulation FMUs in the compiled FMU loop: the components as a list of kernel plans.

:func:`cosim.loop.fmu_loop.fmu_loop` drives one FMU through its
:class:`~plants.fmu.compiled.FMUKernelPlan`; a system is a
:class:`SystemKernelPlan` — per component (in the coupling order of
:mod:`plants.ssp.order`) its plan (function pointers, instance, value
references and buffers), the plan that reads its extra outputs, and the
connections as index arrays: each input fed by the controller's ``u[k]`` or
by a slot of the system's value store through ``factor·v + offset``, each
output read scattered to its slot.  The same calls in the same order as
:meth:`plants.ssp.system.SSPPlant.step` on its :class:`~plants.fmu.plant.FMUPlant`
components, the same arithmetic: the numbers are the generic master's, bit
for bit.  The loop takes either plan: :func:`any_plant_step`,
:func:`any_read_drift` and :func:`any_measured_state` pick the kernel by the
plan's type at compile time.

A status worse than Warning stops the step as for one FMU, with the call's
number in ``irep`` offset by :data:`CALLS` × the component's place; so are
the Warnings' calls; :class:`SystemKernelPlans` hands each to its
component's own status policy (the messages are the generic path's).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.extending import overload

from lbkan_fmu.jit import inline_kernel
from plants.fmu.ccall import DO_STEP, do_step
from plants.fmu.compiled import C_DO_STEP, C_GET_Y, CompiledFMU
from plants.fmu.step_kernels import (R_CALL, R_NWARN, STOP_STATUS, checked, measured_state, plant_step, read_drift,
                                     read_reals_at, set_inputs)

#: Call numbers per component in the reports (``plants.fmu.compiled.C_*`` are below it).
CALLS = 8
#: The fewest places of a plan's component tuples: numba types a tuple with its length, so a
#: system's loop would compile once per component count (about 90 s each); the tuples are
#: padded to a power of two, at least this, and one compile serves every system up to it.
MIN_PLACES = 4


class SystemKernelPlan(NamedTuple):
    """A system of m co-simulation components as :func:`system_step` drives it.

    ``m`` the number of components; ``parts`` (M,) the components' :class:`~plants.fmu.compiled.FMUKernelPlan`
    in stepping order (their ``y`` role: the states read), ``reads`` (M,) the same with ``y`` reading the
    extra outputs (``y_nvr = 0``: none), both padded past ``m`` with the last component's plan up to
    M = :func:`places` (m) (never stepped); ``jacobi`` (0/1); ``store``, ``old`` (n_slots,) the value store
    (the plant's own array) and its copy at the start of a Jacobi step.  Per component ``j``, rows
    ``in_off[j] … in_off[j+1] − 1`` of its inputs: ``in_u`` the controller's input feeding it (−1:
    the store), ``in_slot``, ``in_fac``, ``in_ofs`` its connection, ``plain[j]`` (1: every factor 1
    and offset 0, the value copied), ``uc`` the gathered values; ``st_off``/``st_slot``/``yc`` and
    ``ex_off``/``ex_slot``/``ec`` likewise for the states and the extra outputs read.  ``x_idx``
    (n,) the slots of the controller's states, ``has_f`` and ``f_idx`` (n,) those of the drift.
    """

    m: int
    parts: tuple
    reads: tuple
    jacobi: int
    store: np.ndarray
    old: np.ndarray
    plain: np.ndarray
    in_off: np.ndarray
    in_u: np.ndarray
    in_slot: np.ndarray
    in_fac: np.ndarray
    in_ofs: np.ndarray
    uc: np.ndarray
    st_off: np.ndarray
    st_slot: np.ndarray
    yc: np.ndarray
    ex_off: np.ndarray
    ex_slot: np.ndarray
    ec: np.ndarray
    x_idx: np.ndarray
    has_f: int
    f_idx: np.ndarray


def _csr(rows, dtype):
    """``(offsets (m+1,), flat values)`` of a list of m lists."""
    off = np.zeros(len(rows) + 1, np.int64)
    off[1:] = np.cumsum([len(r) for r in rows])
    return off, np.array([v for r in rows for v in r], dtype=dtype)


def places(m: int) -> int:
    """The length of a system plan's component tuples for ``m`` components: a power of two ≥ ``MIN_PLACES``."""
    return max(MIN_PLACES, 1 << (m - 1).bit_length())


def _padded(plans: list) -> tuple:
    return tuple(plans) + (plans[-1],) * (places(len(plans)) - len(plans))


def system_plan(cfs, reads, gathers, slots, store, old, jacobi, x_idx, f_idx) -> CompiledFMU:
    """The :class:`SystemKernelPlan` of running components, in :class:`~plants.fmu.compiled.CompiledFMU`'s shape.

    ``cfs``, ``reads`` their :meth:`~plants.fmu.compiled.KernelPlans.kernel_plan` and
    :meth:`~plants.fmu.compiled.KernelPlans.observe_plan`, ``gathers`` their input maps
    (``u_pos``/``u_src``/``v_pos``/``v_src``/``fac``/``off``/``plain``), ``slots`` their (states,
    extras) store slots, all in stepping order; ``names`` of the result: each component's call names.
    """
    rows = []
    for g in gathers:
        n = len(g.u_c)
        row = [(-1, 0, 1.0, 0.0)] * n
        for pos, k in zip(g.u_pos, g.u_src):
            row[pos] = (int(k), 0, 1.0, 0.0)
        for pos, slot, fac, off in zip(g.v_pos, g.v_src, g.fac, g.off):
            row[pos] = (-1, int(slot), float(fac), float(off))
        rows.append(row)
    in_off, _ = _csr(rows, np.float64)
    flat = [r for row in rows for r in row]
    col = lambda i, dt: np.array([r[i] for r in flat], dt)
    st_off, st_slot = _csr([list(st) for st, _ in slots], np.int64)
    ex_off, ex_slot = _csr([list(ex) for _, ex in slots], np.int64)
    plan = SystemKernelPlan(len(cfs), _padded([cf.plan for cf in cfs]), _padded([r.plan for r in reads]), int(jacobi),
                            store, old, np.array([int(g.plain) for g in gathers], np.int64), in_off, col(0, np.int64),
                            col(1, np.int64), col(2, np.float64), col(3, np.float64), np.zeros(len(flat)),
                            st_off, st_slot, np.zeros(len(st_slot)), ex_off, ex_slot, np.zeros(len(ex_slot)),
                            np.asarray(x_idx, np.int64), int(len(f_idx) > 0), np.asarray(f_idx, np.int64))
    keep = tuple(k for cf in (*cfs, *reads) for k in cf.keep)
    return CompiledFMU(plan, tuple(cf.names for cf in cfs), keep)


@inline_kernel
def _tag(irep, warn, n0, j):
    """The Warnings noted since ``n0`` (those the buffer holds) marked as component ``j``'s."""
    for i in range(n0, min(irep[R_NWARN], warn.shape[0])):
        warn[i, 0] += CALLS * j


@inline_kernel
def _part_step(sp, j, p, r, src, t, h, u, warn, irep, frep):
    """Component ``j`` (plan ``p``, reads ``r``) from ``t`` to ``t + h``: its inputs gathered from ``u`` and
    ``src``, ``doStep``, its states and extra outputs read and scattered to the store; 0 or the status."""
    a, b = sp.in_off[j], sp.in_off[j + 1]
    for i in range(a, b):
        k = sp.in_u[i]
        if k >= 0:
            sp.uc[i] = u[k]
        elif sp.plain[j]:
            sp.uc[i] = src[sp.in_slot[i]]
        else:       # factor·v + offset, rounded twice as NumPy's store[v_src] * fac + off
            v = src[sp.in_slot[i]] * sp.in_fac[i]
            sp.uc[i] = v + sp.in_ofs[i]
    if set_inputs(p, p.c, p.fn, t, sp.uc[a:b], warn, irep, frep):
        return STOP_STATUS
    if checked(do_step(p.fmi3, p.fn[DO_STEP], p.c, t, h, p.flags, p.flags_addr, p.last_addr), C_DO_STEP, t, 1,
               warn, irep, frep):
        return STOP_STATUS
    if _read_out(sp.store, p, sp.st_off[j], sp.st_off[j + 1], sp.st_slot, sp.yc, t + h, warn, irep, frep):
        return STOP_STATUS
    return _read_out(sp.store, r, sp.ex_off[j], sp.ex_off[j + 1], sp.ex_slot, sp.ec, t + h, warn, irep, frep)


@inline_kernel
def _read_out(store, p, a, b, slot, buf, t, warn, irep, frep):
    """The ``y`` role of plan ``p`` (none: no call) into ``buf[a:b]``, scattered to ``store[slot[a:b]]``; 0 or
    :data:`STOP_STATUS`."""
    if not p.y_nvr:
        return 0
    if read_reals_at(p, p.c, p.fn, p.y_vr, p.y_nvr, p.y_addr, p.y_nval, p.y_buf, p.y_idx, buf[a:b], C_GET_Y, t,
                     warn, irep, frep):
        return STOP_STATUS
    for i in range(a, b):
        store[slot[i]] = buf[i]
    return 0


@inline_kernel
def system_step(sp, t, h, u, y, warn, irep, frep):
    """:meth:`SSPPlant.step` from ``t`` to ``t + h`` with ``u`` held; the states into ``y``; 0 or the status."""
    store = sp.store
    src = store
    if sp.jacobi:       # every component sees the values of t
        for i in range(store.shape[0]):
            sp.old[i] = store[i]
        src = sp.old
    for j in range(sp.m):
        n0 = irep[R_NWARN]
        s = _part_step(sp, j, sp.parts[j], sp.reads[j], src, t, h, u, warn, irep, frep)
        _tag(irep, warn, n0, j)
        if s:
            irep[R_CALL] += CALLS * j
            return s
    for i in range(y.shape[0]):
        y[i] = store[sp.x_idx[i]]
    return 0


@inline_kernel
def system_drift(p, f):
    """A system's drift ``f`` (n,) from its store (read with the outputs of the step before)."""
    for i in range(f.shape[0]):
        f[i] = p.store[p.f_idx[i]]
    return 0


@inline_kernel
def system_states(y, x):
    """A system's ``x`` (n,): its states as read (no state map)."""
    for i in range(x.shape[0]):
        x[i] = y[i]


def _is_system(p) -> bool:
    return isinstance(p, SystemKernelPlan) or getattr(p, "instance_class", None) is SystemKernelPlan


def any_plant_step(p, t, h, u, y, warn, irep, frep):
    """:func:`~plants.fmu.step_kernels.plant_step` of one FMU or :func:`system_step` of a system, by ``p``'s type."""
    return (system_step if _is_system(p) else plant_step)(p, t, h, u, y, warn, irep, frep)


def any_read_drift(p, f, warn, irep, frep):
    """The drift into ``f``: read from the FMU, or :func:`system_drift`; 0 or the status."""
    return system_drift(p, f) if _is_system(p) else read_drift(p, f, warn, irep, frep)


def any_measured_state(p, y, x):
    """``x`` from the step's ``y``: the FMU's state map, or :func:`system_states`."""
    return system_states(y, x) if _is_system(p) else measured_state(p, y, x)


_OPTS = {"error_model": "numpy"}


@overload(any_plant_step, inline="always", jit_options=_OPTS)
def _ol_step(p, t, h, u, y, warn, irep, frep):
    if _is_system(p):
        return lambda p, t, h, u, y, warn, irep, frep: system_step(p, t, h, u, y, warn, irep, frep)
    return lambda p, t, h, u, y, warn, irep, frep: plant_step(p, t, h, u, y, warn, irep, frep)


@overload(any_read_drift, inline="always", jit_options=_OPTS)
def _ol_drift(p, f, warn, irep, frep):
    if _is_system(p):
        return lambda p, f, warn, irep, frep: system_drift(p, f)
    return lambda p, f, warn, irep, frep: read_drift(p, f, warn, irep, frep)


@overload(any_measured_state, inline="always", jit_options=_OPTS)
def _ol_measured(p, y, x):
    if _is_system(p):
        return lambda p, y, x: system_states(y, x)
    return lambda p, y, x: measured_state(p, y, x)


class SystemKernelPlans:
    """The compiled loop's seam of :class:`plants.ssp.system.SSPPlant` (a mixin), as
    :class:`plants.fmu.compiled.KernelPlans` is one FMU's: fit, plan, and the reports handed to the
    components' status policies."""

    def compiled_unfit(self) -> str:
        """Why this system needs the generic master (``""`` when the compiled FMU loop can drive it)."""
        if self._me:
            return "model-exchange components in the SSP system (integrated by the generic master's RK4)"
        if self.observe_names:
            return "observed outputs ([plant] observe)"
        return next((why for why in (self._parts[i].component_unfit() for i in self._cs) if why), "")

    def kernel_plan(self) -> CompiledFMU:
        """The :class:`SystemKernelPlan` of this system, just reset (:meth:`compiled_unfit` must be ``""``)."""
        if self._stepper == self._not_ready:
            raise RuntimeError(f"SSPPlant {self.path.name}: kernel_plan() needs a running system (call reset())")
        cs = self._cs
        cfs = [self._parts[i].kernel_plan() for i in cs]
        reads = [self._parts[i].observe_plan(cf) for i, cf in zip(cs, cfs)]
        return system_plan(cfs, reads, [self._gather[i] for i in cs], [self._slots[i] for i in cs], self._store,
                           self._old, self.coupling == "jacobi", self._x_idx, self._f_idx)

    def kernel_calls(self) -> int:
        """The most FMI calls of one compiled step: set, doStep, get the states, get the extras, per component."""
        return 4 * len(self._cs)

    def kernel_warnings(self, names, warn, n: int) -> None:
        """The first ``n`` Warnings (rows ``(CALLS·j + call, t)``) logged in order by their components."""
        for call, t in warn[:n]:
            j, c = divmod(int(call), CALLS)
            self._parts[self._cs[j]].kernel_warnings(names[j], np.array([[c, t]]), 1)

    def kernel_status(self, names, status: int, call: int, t: float, from_step: bool) -> None:
        """The status policy of the component whose call (``CALLS·j + call``) the kernel stopped at (raises)."""
        j, c = divmod(int(call), CALLS)
        self._parts[self._cs[j]].kernel_status(names[j], status, c, t, from_step)
