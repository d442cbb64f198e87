"""Calls of an FMU's C functions from compiled code, through addresses passed at run time.

A compiled loop over an FMU (:mod:`cosim.loop.fmu_loop`) cannot call the
ctypes objects of :mod:`plants.fmu.binding`; it calls the same C functions
through their addresses (``ctypes.cast(f, c_void_p).value``, an ``int64``).
:func:`ccall` is a numba intrinsic that turns such an address into a C
function pointer (``inttoptr``) of the signature its arguments spell and
calls it.  The address is an ordinary run-time argument, never a constant of
the machine code, so the calling functions are cached on disk
(``cache=True``) and reused by every process, whatever FMU they drive.

Argument types map one to one onto C types: ``int64`` (pointers, as
``arr.ctypes.data``, and ``size_t``), ``int32`` (``int``, ``fmi2Boolean``,
and ``fmi3Boolean`` passed widened — a zero-extended register, as the C ABI
passes a ``bool``), ``float64`` (``double``).  The C function returns an
``int`` status (``fmi2Status`` / ``fmi3Status``).

The FMI functions by the argument list they take (``c`` the component):

* ``(c, vr, nvr, values)``: ``fmi2SetReal``, ``fmi2GetReal``;
* ``(c, vr, nvr, values, nvalues)``: ``fmi3SetFloat64``, ``fmi3GetFloat64``;
* ``(c, t, h, noSetPrior)``: ``fmi2DoStep``;
* ``(c, t, h, noSetPrior, event, terminate, early, lastTime)``: ``fmi3DoStep``;
* ``(c, t)``: ``fmi2SetTime``, ``fmi3SetTime``;
* ``(c, x, nx)``: ``fmi{2,3}SetContinuousStates``, ``fmi2GetDerivatives``,
  ``fmi3GetContinuousStateDerivatives``;
* ``(c, noSetPrior, enterEventMode, terminate)``: ``fmi{2,3}CompletedIntegratorStep``.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.core.errors import TypingError
from numba.extending import intrinsic

from lbkan_fmu.jit import inline_kernel

_ARG_TYPES = (types.int64, types.int32, types.float64)


@intrinsic
def ccall(typingctx, address, args):
    """``ccall(address, (a1, a2, ...)) -> int32``: call the C function at ``address`` with the tuple's items.

    ``address`` : int64; the items: int64, int32 or float64 (module docstring).
    """
    if address != types.int64:
        raise TypingError(f"ccall: the address must be int64, got {address}")
    items = list(args) if isinstance(args, types.BaseTuple) else None
    if items is None or any(t not in _ARG_TYPES for t in items):
        raise TypingError(f"ccall: the arguments must be a tuple of int64, int32 or float64, got {args}")
    sig = types.int32(address, args)

    def codegen(context, builder, signature, llargs):
        addr, tup = llargs
        lltypes = [context.get_value_type(t) for t in items]
        fnty = ir.FunctionType(ir.IntType(32), lltypes)
        fn = builder.inttoptr(addr, fnty.as_pointer())
        values = [builder.extract_value(tup, i) for i in range(len(items))]
        return builder.call(fn, values)

    return sig, codegen


# ---------------------------------------------------------------- the FMI calls of a compiled loop

#: Slots of an FMU plan's address table (:func:`plants.fmu.compiled.kernel_plan`).
SET_U, DO_STEP, GET_REAL, SET_TIME, SET_STATES, GET_DERIVATIVES, COMPLETED = range(7)
#: The statuses (as :mod:`plants.fmu.binding`: these must agree).
WARNING, TERMINATE = 1, 8


@inline_kernel
def reals_io(fmi3, fn, c, vr, nvr, buf, nvalues):
    """``fmi2SetReal``/``fmi2GetReal`` or ``fmi3SetFloat64``/``fmi3GetFloat64`` at ``fn``; the status."""
    if fmi3:
        return ccall(fn, (c, vr, nvr, buf, nvalues))
    return ccall(fn, (c, vr, nvr, buf))


@inline_kernel
def do_step(fmi3, fn, c, t, h, flags, flags_addr, last_addr):
    """``fmi2DoStep`` or ``fmi3DoStep`` at ``fn`` (no FMU state set prior to ``t``); the status.

    FMI 3.0's ``terminateSimulation`` out-argument with OK or Warning gives
    :data:`TERMINATE`, as :meth:`plants.fmu.binding.Fmi3Binding.do_step` does;
    ``flags`` (int32, zeroed here) receives the three Boolean out-arguments,
    ``last_addr`` the ``lastSuccessfulTime`` double.
    """
    if fmi3:
        flags[0] = 0
        flags[1] = 0
        flags[2] = 0
        s = ccall(fn, (c, t, h, np.int32(1), flags_addr, flags_addr + 4, flags_addr + 8, last_addr))
        return TERMINATE if flags[1] != 0 and s <= WARNING else s
    return ccall(fn, (c, t, h, np.int32(1)))


@inline_kernel
def completed_step(fn, c, flags, flags_addr):
    """``fmi{2,3}CompletedIntegratorStep`` at ``fn``: the status; ``flags[3]`` enterEventMode, ``flags[4]`` terminate.

    An FMI 3.0 ``bool`` lands in the first byte of a zeroed int32, so the
    element is non-zero exactly when the flag is set, for either version.
    """
    flags[3] = 0
    flags[4] = 0
    return ccall(fn, (c, np.int32(1), flags_addr + 12, flags_addr + 16))
