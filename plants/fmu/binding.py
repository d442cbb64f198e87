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
What both versions share — the statuses, the log sinks, :class:`MEOps` and
the base class :class:`~plants.fmu.binding_base.Binding` — is in
:mod:`plants.fmu.binding_base`; this module re-exports the statuses and
:class:`MEOps`, the names its users take from it.
"""

from __future__ import annotations

import os
from ctypes import (byref, c_bool, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64,
                    c_uint8, c_uint16, c_uint32, c_uint64, pointer)
from functools import partial
from typing import Callable

from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CoSimulation, fmi2EventInfo, fmi2LastSuccessfulTime, fmi2ModelExchange
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from plants.fmu.binding_base import (DISCARD, ERROR, FATAL, LABELS, OK, TERMINATE, WARNING,  # noqa: F401 (re-exported)
                                     Binding, MEOps, Sink, add_sink, drop_sink, fmi2_callbacks, names)


class Fmi2Binding(Binding):
    CLASSES = {"cs": FMU2Slave, "me": FMU2Model}
    NAMES = names("fmi2", set_real="SetReal", get_real="GetReal", setup="SetupExperiment",
                   get_state="GetFMUstate", set_state="SetFMUstate", free_state="FreeFMUstate",
                   get_derivatives="GetDerivatives", new_discrete_states="NewDiscreteStates")
    SETTERS = {"Real": (c_double, "fmi2SetReal"), "Integer": (c_int, "fmi2SetInteger"),
               "Enumeration": (c_int, "fmi2SetInteger"), "Boolean": (c_int, "fmi2SetBoolean")}
    REAL_TYPES = ("Real",)

    def instantiate(self, logging_on: bool, sink: Sink) -> None:
        """fmi2Instantiate; raises RuntimeError if the FMU returns NULL."""
        self._key = add_sink(sink)
        cb = fmi2_callbacks(self._key)
        self._keep.append(cb)       # FMI 2.0: the struct must stay valid until freeInstance
        kind = fmi2CoSimulation if self.kind == "cs" else fmi2ModelExchange
        uri = (self.unzipdir / "resources").absolute().as_uri()      # as_uri needs an absolute path
        c = self.dll.fmi2Instantiate(self.instance_name.encode(), kind, self.md.guid.encode(), uri.encode(),
                                     byref(cb), 0, 1 if logging_on else 0)
        if not c:
            drop_sink(self._key)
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


class Fmi3Binding(Binding):
    CLASSES = {"cs": FMU3Slave, "me": FMU3Model}
    NAMES = names("fmi3", set_real="SetFloat64", get_real="GetFloat64", get_state="GetFMUState",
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
        self.last_time = last

        def do_step(t, h):
            s = raw(c, t, h, True, pe, pt, pr, pl)
            # terminateSimulation with OK/Warning ends the run like a Discard does
            return TERMINATE if term.value and s <= WARNING else s
        return do_step

    def last_successful_time(self) -> float | None:
        """The ``lastSuccessfulTime`` out-argument of the last fmi3DoStep."""
        last = self.last_time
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


def binding_class(fmi_version: str) -> type[Binding]:
    """The binding for an FMI version string from modelDescription.xml ("2.0", "3.0", ...)."""
    return Fmi2Binding if fmi_version == "2.0" else Fmi3Binding

