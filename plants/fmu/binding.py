"""A thin binding over fmpy's low-level FMI classes, FMI version chosen once per instance.

:class:`Fmi2Binding` and :class:`Fmi3Binding` wrap one fmpy object
(``FMU2Slave``/``FMU2Model``/``FMU3Slave``/``FMU3Model``) and expose the same
small vocabulary, so that :class:`plants.fmu.plant.FMUPlant` never asks which FMI
version it drives:

* cold-path calls (instantiate, initialise, terminate, reset, start values,
  FMU state) that return the raw FMI status ``int``;
* hot-path callables built once after instantiation — ``functools.partial``
  over the raw ctypes function with the component and the preallocated
  buffers already bound, so a call costs one C-level call and returns the
  status ``int`` (no Python list, no exception machinery).

Statuses are never turned into exceptions here: the plant owns the policy
(docs/method.md §5).  The raw functions are the ctypes objects fmpy bound with
``argtypes``/``restype`` (``fmu.dll.fmi2DoStep`` …); fmpy's own Python
wrappers would raise ``FMICallException`` and build ctypes arrays per call.

FMU log messages reach a per-instance ``sink(status, category, message)``.
FMI 2.0 loggers are variadic C functions, which ctypes cannot receive, so
messages go through fmpy's native formatting proxy (``fmpy.logging``), which
forwards to *one* process-wide callback; that callback dispatches on the
``componentEnvironment`` key of each instance (unknown keys — FMUs that other
code instantiated with fmpy's default callbacks — are printed as fmpy would).
"""

from __future__ import annotations

import itertools
import os
import pathlib
from ctypes import (byref, c_bool, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64,
                    c_uint8, c_uint16, c_uint32, c_uint64, c_void_p, cast, pointer)
from functools import partial
from typing import Callable, NamedTuple

import fmpy
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation, fmi2EventInfo,
                       fmi2LastSuccessfulTime, fmi2ModelExchange, fmi2StepFinishedTYPE)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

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


class _Binding:
    """What both FMI versions share: the fmpy object, the component, function names."""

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

    def typed_io(self, op: str, sel) -> tuple[Callable[[], int], object, str]:
        """Get or set (``op``) the values of one :class:`plants.fmu.variables.Selection`.

        Returns the bound call (status ``int``), its value buffer (ctypes, the
        type's C type, ``sel.n_values`` long) and the FMI function's name.
        """
        ctype, setter = self.SETTERS[sel.type]
        fname = setter if op == "set" else setter.replace("Set", "Get", 1)
        vr = (c_uint32 * len(sel.vrs))(*sel.vrs)
        buf = (ctype * sel.n_values)()
        self._keep += [vr, buf]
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


#: The C functions both FMI versions name alike (``fmi2`` or ``fmi3`` before each); :func:`_names`
#: adds a version's own (SetReal / SetFloat64, GetFMUstate / GetFMUState, ...).
_COMMON_NAMES = {"do_step": "DoStep", "free": "FreeInstance", "terminate": "Terminate", "reset": "Reset",
                 "instantiate": "Instantiate", "enter_init": "EnterInitializationMode",
                 "exit_init": "ExitInitializationMode", "set_time": "SetTime", "set_states": "SetContinuousStates",
                 "get_states": "GetContinuousStates", "get_event_indicators": "GetEventIndicators",
                 "completed_integrator_step": "CompletedIntegratorStep", "enter_event_mode": "EnterEventMode",
                 "enter_continuous_time_mode": "EnterContinuousTimeMode"}


def _names(prefix: str, **own: str) -> dict[str, str]:
    """The C function of each operation for the FMI version whose functions start with ``prefix``."""
    return {op: prefix + name for op, name in {**_COMMON_NAMES, **own}.items()}


class Fmi2Binding(_Binding):
    CLASSES = {"cs": FMU2Slave, "me": FMU2Model}
    NAMES = _names("fmi2", set_real="SetReal", get_real="GetReal", setup="SetupExperiment",
                   get_state="GetFMUstate", set_state="SetFMUstate", free_state="FreeFMUstate",
                   get_derivatives="GetDerivatives", new_discrete_states="NewDiscreteStates")
    SETTERS = {"Real": (c_double, "fmi2SetReal"), "Integer": (c_int, "fmi2SetInteger"),
               "Enumeration": (c_int, "fmi2SetInteger"), "Boolean": (c_int, "fmi2SetBoolean")}
    REAL_TYPES = ("Real",)

    def instantiate(self, logging_on: bool, sink: Sink) -> None:
        """fmi2Instantiate; raises RuntimeError if the FMU returns NULL."""
        self._key = next(_KEYS)
        _SINKS[self._key] = sink
        cb = fmi2CallbackFunctions()
        cb.logger = _FMI2_LOGGER
        cb.allocateMemory = _FMI2_ALLOC
        cb.freeMemory = _FMI2_FREE
        cb.stepFinished = fmi2StepFinishedTYPE()
        cb.componentEnvironment = self._key
        if _add_logger_proxy is not None:
            _add_logger_proxy(byref(cb))
        self._keep.append(cb)       # FMI 2.0: the struct must stay valid until freeInstance
        kind = fmi2CoSimulation if self.kind == "cs" else fmi2ModelExchange
        uri = (self.unzipdir / "resources").absolute().as_uri()      # as_uri needs an absolute path
        c = self.dll.fmi2Instantiate(self.instance_name.encode(), kind, self.md.guid.encode(), uri.encode(),
                                     byref(cb), 0, 1 if logging_on else 0)
        if not c:
            _SINKS.pop(self._key, None)
            raise RuntimeError("fmi2Instantiate returned NULL")
        self.c = c

    def _set(self, f, vr, n, val):
        return f(self.c, vr, n, val)

    def _bind(self, f, vr, n_vr, buf, n_values):
        return partial(f, self.c, vr, n_vr, buf)

    def enter_initialization(self, t0: float) -> tuple[int, str]:
        s = self.dll.fmi2SetupExperiment(self.c, 0, 0.0, t0, 0, 0.0)
        if s > WARNING:
            return s, "fmi2SetupExperiment"
        return max(s, self.dll.fmi2EnterInitializationMode(self.c)), "fmi2EnterInitializationMode"

    def real_setter(self, vr, n, buf) -> Callable[[], int]:
        return partial(self.dll.fmi2SetReal, self.c, vr, n, buf)

    def real_getter(self, vr, n, buf) -> Callable[[], int]:
        return partial(self.dll.fmi2GetReal, self.c, vr, n, buf)

    def do_step(self) -> Callable[[float, float], int]:
        raw, c = self.dll.fmi2DoStep, self.c

        def do_step(t, h):
            return raw(c, t, h, 1)
        return do_step

    def last_successful_time(self) -> float | None:
        """fmi2GetRealStatus(fmi2LastSuccessfulTime) after a Discard, or None if not provided."""
        value = c_double()
        if self.dll.fmi2GetRealStatus(self.c, fmi2LastSuccessfulTime, byref(value)) != OK:
            return None
        return value.value

    def me_ops(self) -> MEOps:
        d, c = self.dll, self.c
        enter, term = c_int(), c_int()
        pe, pt = pointer(enter), pointer(term)
        raw_completed, raw_new = d.fmi2CompletedIntegratorStep, d.fmi2NewDiscreteStates
        info = fmi2EventInfo()
        pinfo = pointer(info)

        def completed():
            return raw_completed(c, 1, pe, pt), enter.value, term.value

        def new_discrete_states():
            s = raw_new(c, pinfo)
            return (s, info.newDiscreteStatesNeeded, info.terminateSimulation, info.valuesOfContinuousStatesChanged,
                    info.nextEventTimeDefined, info.nextEventTime)

        self._keep += [enter, term, pe, pt, info, pinfo]
        return MEOps(partial(d.fmi2SetTime, c), partial(d.fmi2SetContinuousStates, c),
                     partial(d.fmi2GetDerivatives, c), partial(d.fmi2GetContinuousStates, c),
                     partial(d.fmi2GetEventIndicators, c), completed, partial(d.fmi2EnterEventMode, c),
                     new_discrete_states, partial(d.fmi2EnterContinuousTimeMode, c))


class Fmi3Binding(_Binding):
    CLASSES = {"cs": FMU3Slave, "me": FMU3Model}
    NAMES = _names("fmi3", set_real="SetFloat64", get_real="GetFloat64", get_state="GetFMUState",
                   set_state="SetFMUState", free_state="FreeFMUState",
                   get_derivatives="GetContinuousStateDerivatives", new_discrete_states="UpdateDiscreteStates")
    _INTS = {"Int8": c_int8, "UInt8": c_uint8, "Int16": c_int16, "UInt16": c_uint16, "Int32": c_int32,
             "UInt32": c_uint32, "Int64": c_int64, "UInt64": c_uint64}
    SETTERS = {"Float64": (c_double, "fmi3SetFloat64"), "Float32": (c_float, "fmi3SetFloat32"),
               "Boolean": (c_bool, "fmi3SetBoolean"), "Enumeration": (c_int64, "fmi3SetInt64"),
               **{k: (v, f"fmi3Set{k}") for k, v in _INTS.items()}}
    REAL_TYPES = ("Float64",)

    def instantiate(self, logging_on: bool, sink: Sink) -> None:
        """fmi3InstantiateCoSimulation / ...ModelExchange; raises RuntimeError on NULL."""
        def log(env, status, category, message):
            try:
                sink(status, category.decode("utf-8", "replace") if category else "",
                     message.decode("utf-8", "replace") if message else "")
            except Exception:   # never unwind through the FMU's C frames
                pass

        cb = fmi3LogMessageCallback(log)
        self._keep.append(cb)
        resources = (os.path.join(str(self.unzipdir), "resources") + os.path.sep).encode()
        name, token = self.instance_name.encode(), self.md.guid.encode()
        if self.kind == "cs":
            update = fmi3IntermediateUpdateCallback()
            required = (c_uint32 * 0)()
            self._keep += [update, required]
            # No event mode, no early return: a plain fixed-step slave (docs/method.md §5).
            c = self.dll.fmi3InstantiateCoSimulation(name, token, resources, False, logging_on, False, False,
                                                     required, 0, None, cb, update)
        else:
            c = self.dll.fmi3InstantiateModelExchange(name, token, resources, False, logging_on, None, cb)
        if not c:
            raise RuntimeError(f"fmi3Instantiate{'CoSimulation' if self.kind == 'cs' else 'ModelExchange'} "
                               "returned NULL")
        self.c = c

    def _set(self, f, vr, n, val):
        return f(self.c, vr, n, val, n)

    def _bind(self, f, vr, n_vr, buf, n_values):
        return partial(f, self.c, vr, n_vr, buf, n_values)

    def enter_initialization(self, t0: float) -> tuple[int, str]:
        return self.dll.fmi3EnterInitializationMode(self.c, False, 0.0, t0, False, 0.0), \
            "fmi3EnterInitializationMode"

    def real_setter(self, vr, n, buf) -> Callable[[], int]:
        return partial(self.dll.fmi3SetFloat64, self.c, vr, n, buf, n)

    def real_getter(self, vr, n, buf) -> Callable[[], int]:
        return partial(self.dll.fmi3GetFloat64, self.c, vr, n, buf, n)

    def do_step(self) -> Callable[[float, float], int]:
        raw, c = self.dll.fmi3DoStep, self.c
        event, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
        pe, pt, pr, pl = pointer(event), pointer(term), pointer(early), pointer(last)
        self._keep += [event, term, early, last, pe, pt, pr, pl]
        self._last = last

        def do_step(t, h):
            s = raw(c, t, h, True, pe, pt, pr, pl)
            # terminateSimulation with OK/Warning ends the run like a Discard does
            return TERMINATE if term.value and s <= WARNING else s
        return do_step

    def last_successful_time(self) -> float | None:
        """The ``lastSuccessfulTime`` out-argument of the last fmi3DoStep."""
        last = getattr(self, "_last", None)
        return None if last is None else last.value

    def me_ops(self) -> MEOps:
        d, c = self.dll, self.c
        enter, term = c_bool(), c_bool()
        pe, pt = pointer(enter), pointer(term)
        flags = [c_bool() for _ in range(5)]
        nxt = c_double()
        pf = [pointer(f) for f in flags]
        pn = pointer(nxt)
        raw_completed, raw_update = d.fmi3CompletedIntegratorStep, d.fmi3UpdateDiscreteStates
        again, stop, _nominals, changed, defined = flags

        def completed():
            return raw_completed(c, True, pe, pt), enter.value, term.value

        def new_discrete_states():
            s = raw_update(c, pf[0], pf[1], pf[2], pf[3], pf[4], pn)
            return s, again.value, stop.value, changed.value, defined.value, nxt.value

        self._keep += [enter, term, pe, pt, nxt, pn, *flags, *pf]
        return MEOps(partial(d.fmi3SetTime, c), partial(d.fmi3SetContinuousStates, c),
                     partial(d.fmi3GetContinuousStateDerivatives, c), partial(d.fmi3GetContinuousStates, c),
                     partial(d.fmi3GetEventIndicators, c), completed, partial(d.fmi3EnterEventMode, c),
                     new_discrete_states, partial(d.fmi3EnterContinuousTimeMode, c))


def binding_class(fmi_version: str) -> type[_Binding]:
    """The binding for an FMI version string from modelDescription.xml ("2.0", "3.0", ...)."""
    return Fmi2Binding if fmi_version == "2.0" else Fmi3Binding

