"""What a compiled loop needs to drive an :class:`~plants.fmu.plant.FMUPlant` itself: the C addresses and buffers.

:meth:`FMUPlant.compiled_unfit` (:func:`unfit_reason`) says (before the run)
whether the plant's features fit a compiled loop; :meth:`FMUPlant.kernel_plan`
(:func:`build_plan`, after ``reset``) gathers the component
pointer, the addresses of the FMU's own C functions (the very functions the
binding's ctypes objects call), the value references and the buffers into an
:class:`FMUKernelPlan` that :mod:`cosim.loop.fmu_loop` takes, and the names of
the calls for the messages of the status policy.  For model exchange the
solver's state lives in the :class:`~plants.fmu.model_exchange.ModelExchange`
buffers, so that the compiled solver and the Python one (which takes over a
step with an event) share it.
"""

from __future__ import annotations

import ctypes
import math
from typing import NamedTuple

import numpy as np

from plants.fmu.ccall import COMPLETED, DO_STEP, GET_DERIVATIVES, GET_REAL, SET_STATES, SET_TIME, SET_U

#: Call identifiers of the kernel's reports (what :attr:`CompiledFMU.names` names).
C_SET_U, C_DO_STEP, C_GET_Y, C_SET_TIME, C_SET_STATES, C_GET_DER, C_COMPLETED, C_GET_F = range(8)


class FMUKernelPlan(NamedTuple):
    """One running FMU instance as a compiled loop drives it.

    ``fmi3``, ``me`` (0/1); ``c`` the component; ``fn`` (7,) int64 C
    addresses by the slots of :mod:`plants.fmu.ccall`; per role (``u``
    inputs, ``y`` states, ``f`` drift) the value-reference array's address,
    their count, the float64 buffer (``*_buf``) and its address, the number of
    values and, for ``y``/``f``, the gather index ``*_idx`` (buffer position
    of each element); ``has_f``; the state map ``mapped``, ``scale``,
    ``offset`` (n,); ``flags`` (8,) int32 out-arguments and their address,
    ``last_addr`` FMI 3.0's ``lastSuccessfulTime`` (the binding's own double).
    Model exchange: ``nx``, ``n_sub``, ``rk4``, ``me_idx`` (each state's place
    in x; empty: read the states by get), the solver arrays ``x, xs, k1, k2,
    k3, k4`` (nx,) and their addresses ``addr`` (6,), ``next_event`` (1,).
    """

    fmi3: int
    me: int
    c: int
    fn: np.ndarray
    u_vr: int
    u_nvr: int
    u_buf: np.ndarray
    u_addr: int
    u_nval: int
    y_vr: int
    y_nvr: int
    y_buf: np.ndarray
    y_addr: int
    y_nval: int
    y_idx: np.ndarray
    f_vr: int
    f_nvr: int
    f_buf: np.ndarray
    f_addr: int
    f_nval: int
    f_idx: np.ndarray
    has_f: int
    mapped: int
    scale: np.ndarray
    offset: np.ndarray
    flags: np.ndarray
    flags_addr: int
    last_addr: int
    nx: int
    n_sub: int
    rk4: int
    me_idx: np.ndarray
    x: np.ndarray
    xs: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    addr: np.ndarray
    next_event: np.ndarray


class CompiledFMU(NamedTuple):
    """:attr:`plan` for the kernel, :attr:`names` (the FMI function of each ``C_*`` call) and :attr:`keep`
    (the arrays whose addresses the plan holds)."""

    plan: FMUKernelPlan
    names: tuple
    keep: tuple


def _address(f) -> int:
    return ctypes.cast(f, ctypes.c_void_p).value


def unfit_reason(spec, real_types: tuple[str, ...]) -> str:
    """Why a plant of ``spec`` (its binding's ``REAL_TYPES``) needs the generic loop (``""``: a compiled one fits)."""
    ins = spec.sel_inputs
    if not (len(ins) == 1 and ins[0].direct and ins[0].type in real_types):
        return "FMU inputs other than one set of Float64 variables in order (integer, Boolean, array elements)"
    if spec.sel_states is None or spec.sel_states.type not in real_types:
        return "FMU states that are not Float64 variables"
    if spec.sel_drift is not None and spec.sel_drift.type not in real_types:
        return "FMU drift outputs that are not Float64 variables"
    if spec.observe:
        return "observed FMU outputs ([plant] observe)"
    if spec.kind == "me" and spec.n_event_indicators:
        return "a model-exchange FMU with event indicators (state events are located by the generic loop)"
    return ""


def _role(b, sel, keep):
    """``(vr address, nvr, buffer, buffer address, nvalues, gather index)`` of a Float64 selection (or none),
    bound by the binding's own :meth:`~plants.fmu.binding_base.Binding.buffers`."""
    if sel is None:
        vr, buf = np.zeros(1, np.uint32), np.zeros(1)
        keep += [vr, buf]
        return vr.ctypes.data, 0, buf, buf.ctypes.data, 0, np.zeros(0, np.int64)
    c_vr, c_buf = b.buffers(sel, keep=False)     # the plan keeps them (CompiledFMU.keep)
    buf = np.ctypeslib.as_array(c_buf)      # float64: unfit_reason admits only the binding's REAL_TYPES
    keep += [c_vr, c_buf, buf]
    return (ctypes.addressof(c_vr), len(sel.vrs), buf, buf.ctypes.data, sel.n_values,
            np.array(sel.index, dtype=np.int64))


def build_plan(b, spec, me, smap, n_substeps: int, rk4: bool) -> CompiledFMU:
    """The :class:`CompiledFMU` of a running instance (:func:`unfit_reason` must be ``""``).

    ``b`` its binding (:mod:`plants.fmu.binding`), ``spec`` its
    :class:`~plants.fmu.description.PlantSpec`, ``me`` its
    :class:`~plants.fmu.model_exchange.ModelExchange` solver (None: co-simulation),
    ``smap`` its state map ``(scale, offset)`` or None, ``n_substeps`` and
    ``rk4`` the model-exchange solver's; what :meth:`KernelPlans.kernel_plan` hands over.
    """
    fmi3 = int(spec.fmi_version != "2.0")
    d, keep = b.dll, []
    set_name, get_name = b.name("set_real"), b.name("get_real")
    fn = np.zeros(7, dtype=np.int64)
    fn[SET_U], fn[GET_REAL] = _address(getattr(d, set_name)), _address(getattr(d, get_name))
    if me is None:
        fn[DO_STEP] = _address(getattr(d, b.name("do_step")))
    else:
        for slot, op in ((SET_TIME, "set_time"), (SET_STATES, "set_states"), (GET_DERIVATIVES, "get_derivatives"),
                         (COMPLETED, "completed_integrator_step")):
            fn[slot] = _address(getattr(d, b.name(op)))
    u, y, f = (_role(b, sel, keep) for sel in (spec.sel_inputs[0], spec.sel_states, spec.sel_drift))
    n = len(spec.states)
    scale, offset = (np.ones(n), np.zeros(n)) if smap is None else (np.array(smap[0]), np.array(smap[1]))
    flags = np.zeros(8, dtype=np.int32)
    last = b.last_time      # FMI 3.0 CS: the double the status policy reads after a Discard
    last_addr = ctypes.addressof(last) if last is not None else 0
    if me is None:
        nx, n_sub, rk4, me_idx = 0, 1, 1, np.zeros(0, np.int64)
        solver = [np.zeros(1) for _ in range(6)]
        addr = np.zeros(6, np.int64)
        next_event = np.full(1, math.inf)
    else:
        nx, n_sub, rk4 = me.nx, int(n_substeps), int(rk4)
        me_idx = np.zeros(0, np.int64) if me.idx is None else np.asarray(me.idx, dtype=np.int64)
        names = ("x", "xs", "k1", "k2", "k3", "k4")
        solver = [me.v[k] for k in names]
        addr = np.array([a.ctypes.data for a in solver], dtype=np.int64)     # numpy views of the ctypes arrays
        next_event = np.full(1, me.next_event)
    keep += [flags, fn, scale, offset, *solver]
    plan = FMUKernelPlan(fmi3, int(me is not None), int(b.c), fn, u[0], u[1], u[2], u[3], u[4],
                         *y, *f, int(spec.sel_drift is not None), int(smap is not None), scale, offset,
                         flags, flags.ctypes.data, last_addr, nx, n_sub, rk4, me_idx, *solver, addr, next_event)
    names = (set_name, b.name("do_step"), get_name, b.name("set_time"), b.name("set_states"),
             b.name("get_derivatives"), b.name("completed_integrator_step"), get_name)
    return CompiledFMU(plan, names, tuple(keep))


class KernelPlans:
    """The compiled loops' seam of :class:`plants.fmu.plant.FMUPlant` (a mixin): fit and plan, both public.

    The loops take what they need through these two methods, never from the
    plant's private attributes.
    """

    def compiled_unfit(self) -> str:
        """Why this plant's features need the generic loop (``""`` when a compiled loop can drive it)."""
        return unfit_reason(self._spec, self._binding_cls.REAL_TYPES)

    def component_unfit(self) -> str:
        """Why this plant, a co-simulation component of an SSP system (:mod:`plants.ssp.system_kernels`), needs the
        generic master (``""``: a compiled loop steps it, its states and one Float64 selection of ``observe``
        read through :meth:`kernel_plan` and :meth:`observe_plan`)."""
        spec, real = self._spec, self._binding_cls.REAL_TYPES
        ins, obs = spec.sel_inputs, spec.sel_observe
        what = f"SSP component {self.path.name}"
        if spec.kind != "cs":
            return f"{what}: model exchange (integrated by the generic master's RK4)"
        if not (len(ins) == 1 and ins[0].direct and ins[0].type in real):
            return f"{what}: inputs other than one set of Float64 variables in order"
        if spec.sel_states is not None and spec.sel_states.type not in real:
            return f"{what}: states that are not Float64 variables"
        if len(obs) > 1 or (obs and obs[0].type not in real):
            return f"{what}: outputs read that are not Float64 variables"
        return ""

    def kernel_calls(self) -> int:
        """The most FMI calls (so Warnings) one compiled step of this plant makes, its drift read included."""
        me_calls = 3 * (4 if self.integrator == "rk4" else 1) + 3
        return 4 + (me_calls * self.n_substeps if self.kind == "me" else 1)

    def observe_plan(self, cf: CompiledFMU) -> CompiledFMU:
        """``cf`` (this plant's :meth:`kernel_plan`) with its ``y`` role reading the ``observe`` outputs instead
        of the states: one Float64 selection, or none (``y_nvr = 0``); what an SSP system reads of a component
        beside its states (:mod:`plants.ssp.system_kernels`)."""
        sels = self._spec.sel_observe
        if len(sels) > 1 or (sels and sels[0].type not in self._binding_cls.REAL_TYPES):
            raise ValueError(f"FMUPlant {self.path.name}: observe_plan() reads one Float64 selection only")
        keep = list(cf.keep)
        y = _role(self._b, sels[0] if sels else None, keep)
        plan = cf.plan._replace(y_vr=y[0], y_nvr=y[1], y_buf=y[2], y_addr=y[3], y_nval=y[4], y_idx=y[5])
        return CompiledFMU(plan, cf.names, tuple(keep))

    def kernel_plan(self) -> CompiledFMU:
        """The :class:`CompiledFMU` of this plant, just reset (:meth:`compiled_unfit` must be ``""``)."""
        if self._b is None or not self._initialized:
            raise RuntimeError(f"FMUPlant {self.path.name}: kernel_plan() needs a running FMU (call reset())")
        return build_plan(self._b, self._spec, self._me, self._state_map, self.n_substeps,
                           self.integrator == "rk4")
