"""What the two FMI bindings of :mod:`plants.fmu.binding` share: statuses, log sinks, the base class.

- the FMI status codes and their labels;
- the sinks of the FMU log messages, ``sink(status, category, message)`` one
  per instance, and the FMI 2.0 callback struct whose logger reaches them
  (FMI 2.0 loggers are variadic C functions, which ctypes cannot receive, so
  messages go through fmpy's native formatting proxy, ``fmpy.logging``, which
  forwards to *one* process-wide callback; that callback dispatches on the
  ``componentEnvironment`` key of each instance, and unknown keys — FMUs that
  other code instantiated with fmpy's default callbacks — are printed as fmpy
  would);
- :class:`MEOps`, the model-exchange calls with the component bound;
- :class:`Binding`, the base of both: the fmpy object, the component, the
  function names and the cold-path calls (raw FMI status ``int`` each).
"""

from __future__ import annotations

import itertools
import os
import pathlib
from ctypes import byref, c_uint32, c_void_p, cast
from typing import Callable, NamedTuple

import fmpy
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2StepFinishedTYPE)

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
#: Pseudo-status: the call succeeded but the FMU asked to end the simulation
#: (FMI 3.0 doStep ``terminateSimulation``).
TERMINATE = 8
LABELS = {OK: "OK", WARNING: "Warning", DISCARD: "Discard", ERROR: "Error", FATAL: "Fatal", 5: "Pending",
          TERMINATE: "terminateSimulation"}

Sink = Callable[[int, str, str], None]

# ---------------------------------------------------------------- FMI 2.0 logging

_SINKS: dict[int, Sink] = {}
_KEYS = itertools.count(1)


def _fmi2_dispatch(env, instance_name, status, category, message):
    text = message.decode("utf-8", "replace") if message else ""
    sink = _SINKS.get(env or 0)
    try:
        if sink is None:    # an FMU instantiated elsewhere with fmpy's default callbacks
            print(f"[{LABELS.get(status, status)}] {text}")
        else:
            sink(status, category.decode("utf-8", "replace") if category else "", text)
    except Exception:       # an exception must never unwind through the FMU's C frames
        pass


# Module-level on purpose: the C side keeps these pointers for the life of the process.
_FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
# The C allocator itself, not a Python thunk around it: no GIL round trip per allocation.
_FMI2_ALLOC = cast(fmpy.calloc, fmi2CallbackAllocateMemoryTYPE)
_FMI2_FREE = cast(fmpy.free, fmi2CallbackFreeMemoryTYPE)
try:
    from fmpy.logging import addLoggerProxy as _add_logger_proxy
except Exception:   # no native proxy for this platform: messages arrive unformatted
    _add_logger_proxy = None



def add_sink(sink: Sink) -> int:
    """Register an instance's log sink; returns its key (the FMI 2.0 ``componentEnvironment``)."""
    key = next(_KEYS)
    _SINKS[key] = sink
    return key


def drop_sink(key: int) -> None:
    """Forget the sink of ``key`` (the instance is gone, or was never created)."""
    _SINKS.pop(key, None)


def fmi2_callbacks(key: int) -> fmi2CallbackFunctions:
    """The FMI 2.0 callback struct of the instance whose sink is ``key`` (keep it until freeInstance)."""
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER
    cb.allocateMemory = _FMI2_ALLOC
    cb.freeMemory = _FMI2_FREE
    cb.stepFinished = fmi2StepFinishedTYPE()
    cb.componentEnvironment = key
    if _add_logger_proxy is not None:
        _add_logger_proxy(byref(cb))
    return cb


#: Objects of instances that returned Fatal: never freed (no further FMI call
#: is allowed), so the callbacks they point at must outlive them.
_ABANDONED: list = []


class MEOps(NamedTuple):
    """Model-exchange calls with the component bound; each returns the status first."""

    set_time: Callable            # (t) -> status
    set_states: Callable          # (buf, nx) -> status
    get_derivatives: Callable     # (buf, nx) -> status
    get_states: Callable          # (buf, nx) -> status
    get_event_indicators: Callable  # (buf, nz) -> status
    completed_integrator_step: Callable  # () -> (status, enter_event_mode, terminate)
    enter_event_mode: Callable    # () -> status
    new_discrete_states: Callable  # () -> (status, again, terminate, x_changed, next_defined, next_time)
    enter_continuous_time_mode: Callable  # () -> status


class Binding:
    """What both FMI versions share: the fmpy object, the component, function names.

    Attributes
    ----------
    dll : ctypes.CDLL
        The FMU's binary (fmpy's, its functions bound with ``argtypes``).
    c : int or None
        The component (instance pointer); None before ``instantiate`` and after ``free``.
    last_time : ctypes.c_double or None
        FMI 3.0 co-simulation: the ``lastSuccessfulTime`` out-argument of
        ``fmi3DoStep`` (set by :meth:`do_step`; a compiled loop passes its
        address); None otherwise.
    """

    CLASSES: dict = {}
    NAMES: dict[str, str] = {}
    #: type name -> (ctypes element type, FMI setter name), for start values
    SETTERS: dict[str, tuple] = {}
    REAL_TYPES: tuple[str, ...] = ()

    def __init__(self, md, kind: str, unzipdir: pathlib.Path, instance_name: str):
        iface = md.coSimulation if kind == "cs" else md.modelExchange
        self.kind = kind
        self.md = md
        self.unzipdir = pathlib.Path(unzipdir)
        self.instance_name = instance_name
        cwd = os.getcwd()
        try:
            self.fmu = self.CLASSES[kind](guid=md.guid, unzipDirectory=str(unzipdir),
                                          modelIdentifier=iface.modelIdentifier, instanceName=instance_name)
        finally:
            # fmpy changes into the binaries folder to load the library and, when loading fails, does not
            # change back: the folder goes with the extraction, leaving the process in no directory.
            os.chdir(cwd)
        self.dll = self.fmu.dll
        self.c = None
        self._keep: list = []
        self._key = 0
        self.last_time = None

    def _set(self, f, vr, n, val) -> int:
        raise NotImplementedError

    def name(self, op: str) -> str:
        """The FMI function behind the logical operation ``op`` (for messages)."""
        return self.NAMES[op]

    def set_values(self, type_name: str, vrs, values) -> tuple[int, str]:
        """Set variables of one type (start values, parameters; arrays flattened row-major in
        ``values``); returns ``(status, function)``."""
        ctype, fname = self.SETTERS[type_name]
        n = len(vrs)
        vr = (c_uint32 * n)(*vrs)
        val = (ctype * len(values))(*values)
        if len(values) == n:
            return self._set(getattr(self.dll, fname), vr, n, val), fname
        return self._bind(getattr(self.dll, fname), vr, n, val, len(values))(), fname

    def buffers(self, sel, keep: bool = True) -> tuple[object, object]:
        """The value-reference array (``uint32``, ``len(sel.vrs)``) and the zeroed value buffer (the type's
        C type, ``sel.n_values`` long) of one :class:`plants.fmu.variables.Selection`: the one binding of a
        selection, for :meth:`typed_io` and the compiled loops' plan (:func:`plants.fmu.compiled.build_plan`).

        ``keep``: kept alive with the instance (else the caller keeps them: a plan, built once per run).
        """
        ctype, _ = self.SETTERS[sel.type]
        vr = (c_uint32 * len(sel.vrs))(*sel.vrs)
        buf = (ctype * sel.n_values)()
        if keep:
            self._keep += [vr, buf]
        return vr, buf

    def typed_io(self, op: str, sel) -> tuple[Callable[[], int], object, str]:
        """Get or set (``op``) the values of one :class:`plants.fmu.variables.Selection`.

        Returns the bound call (status ``int``), its value buffer (:meth:`buffers`)
        and the FMI function's name.
        """
        setter = self.SETTERS[sel.type][1]
        fname = setter if op == "set" else setter.replace("Set", "Get", 1)
        vr, buf = self.buffers(sel)
        return self._bind(getattr(self.dll, fname), vr, len(sel.vrs), buf, sel.n_values), buf, fname

    def get_text(self, type_name: str, vrs) -> list:
        """String or Binary values through fmpy's wrappers (which raise on a non-OK status)."""
        self.fmu.component = self.c
        return self.fmu.getString(list(vrs)) if type_name == "String" else self.fmu.getBinary(list(vrs))

    def free(self) -> None:
        """freeInstance, then unload the library (after an Error too, never after Fatal)."""
        c, self.c = self.c, None
        try:
            if c:
                getattr(self.dll, self.NAMES["free"])(c)
        finally:
            self.fmu.freeLibrary()
            _SINKS.pop(self._key, None)
            self._keep.clear()

    def unload(self) -> None:
        """Unload the library of an instance that was never created."""
        self.fmu.freeLibrary()

    def abandon(self) -> None:
        """After Fatal: no further call on the FMU; keep what it may still point at alive."""
        _ABANDONED.append((self.fmu, self._keep[:]))
        self.c = None

    def terminate(self) -> int:
        return getattr(self.dll, self.NAMES["terminate"])(self.c)

    def reset(self) -> int:
        return getattr(self.dll, self.NAMES["reset"])(self.c)

    def exit_initialization(self) -> int:
        return getattr(self.dll, self.NAMES["exit_init"])(self.c)

    def get_fmu_state(self) -> tuple[int, c_void_p]:
        state = c_void_p()
        return getattr(self.dll, self.NAMES["get_state"])(self.c, byref(state)), state

    def set_fmu_state(self, state: c_void_p) -> int:
        return getattr(self.dll, self.NAMES["set_state"])(self.c, state)

    def free_fmu_state(self, state: c_void_p) -> int:
        return getattr(self.dll, self.NAMES["free_state"])(self.c, byref(state))


#: The C functions both FMI versions name alike (``fmi2`` or ``fmi3`` before each); :func:`names`
#: adds a version's own (SetReal / SetFloat64, GetFMUstate / GetFMUState, ...).
_COMMON_NAMES = {"do_step": "DoStep", "free": "FreeInstance", "terminate": "Terminate", "reset": "Reset",
                 "instantiate": "Instantiate", "enter_init": "EnterInitializationMode",
                 "exit_init": "ExitInitializationMode", "set_time": "SetTime", "set_states": "SetContinuousStates",
                 "get_states": "GetContinuousStates", "get_event_indicators": "GetEventIndicators",
                 "completed_integrator_step": "CompletedIntegratorStep", "enter_event_mode": "EnterEventMode",
                 "enter_continuous_time_mode": "EnterContinuousTimeMode"}


def names(prefix: str, **own: str) -> dict[str, str]:
    """The C function of each operation for the FMI version whose functions start with ``prefix``."""
    return {op: prefix + name for op, name in {**_COMMON_NAMES, **own}.items()}
