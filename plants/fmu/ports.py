"""The typed reads and writes of one FMU instance, built once per run for :class:`plants.fmu.plant.FMUPlant`.

Each role of a :class:`plants.fmu.description.PlantSpec` (inputs, states,
drift, observe) becomes bound ``fmiGet*``/``fmiSet*`` calls over
preallocated ctypes buffers (:meth:`plants.fmu.binding_base.Binding.typed_io`),
one per FMI type.  Where a selection is *direct* (scalars, or whole arrays in
order) the numpy view of the buffer is the value itself; otherwise elements
are gathered from (or scattered into) the buffer by index — an array input
of which only some elements are driven keeps the others at the values the
FMU had after initialisation.

Integer inputs (FMI 2.0 Integer, FMI 3.0 Int8 … UInt64, Enumeration) get ``u``
rounded to the nearest integer, halves away from zero (2.5 → 3, −2.5 → −3),
then saturated to the type's range (300 → Int8 127, −1 → UInt8 0); the first
saturation of each input in a run is logged as a warning.  Boolean inputs get
``u ≠ 0``.  :meth:`Ports.sent` is what the FMU gets, as floats: the Recorder's
``u`` (:attr:`plants.fmu.plant.FMUPlant.sent_inputs`).

Observed String and Binary outputs are read at each recorded sample; each
change is written to the plant's log with the time, a String as its text
(FMI 2.0 hands it over as bytes: decoded as UTF-8), a Binary as hex, and kept
in :attr:`Observing.text_changes` (a run's ``strings.csv``).
"""

from __future__ import annotations

import math

import numpy as np

from plants.fmu.variables import FLOAT_TYPES, INT_TYPES, TEXT_TYPES

def round_half_away(v: np.ndarray) -> np.ndarray:
    """``v`` rounded to the nearest integer, halves away from zero (exact: ``v − trunc(v)`` is exact)."""
    r = np.trunc(v)
    return r + np.sign(v) * (np.abs(v - r) >= 0.5)


def integer_range(dtype) -> tuple[float, float]:
    """The floats nearest inside the range of the integer ``dtype`` (2**64 − 1 is no float: the one below)."""
    info = np.iinfo(dtype)
    lo, hi = float(info.min), float(info.max)
    return lo, (hi if int(hi) <= info.max else float(np.nextafter(hi, 0.0)))


class _IntegerWrite:
    """The conversion of ``u`` for one integer selection: round, saturate, warn once per input."""

    def __init__(self, plant, sel, dtype):
        self.plant, self.type, self.labels = plant, sel.type, sel.labels
        self.lo, self.hi = integer_range(dtype)
        self.warned: set[int] = set()

    def __call__(self, v: np.ndarray, t: float | None = None) -> np.ndarray:
        r = round_half_away(np.asarray(v, dtype=float))
        out = np.clip(r, self.lo, self.hi)
        if t is not None and not np.array_equal(out, r):
            for j in np.flatnonzero(out != r):
                if j not in self.warned and r[j] == r[j]:
                    self.warned.add(j)
                    self.plant.warn(f"input {self.labels[j]}: u = {v[j]:.17g} is outside the {self.type} range "
                                     f"[{int(self.lo)}, {int(self.hi)}]: {int(out[j])} sent (saturated; said once "
                                     "per input and run)")
        return out


class Observing:
    """The optional plant methods of :mod:`plants.protocol` an FMU plant offers (mixin of FMUPlant)."""

    #: ``(t, label, text)`` of each change of an observed String or Binary output in the run.
    _text_log: list = []
    #: After the FMU ended the run: ``(drift, observed)`` where it stopped (:meth:`StatusPolicy.terminated`).
    _final = None

    @property
    def observe_groups(self) -> list[tuple[np.dtype, tuple[str, ...]]]:
        """``(dtype, labels)`` of each array :meth:`observed` returns (numeric and Boolean outputs): the one
        definition (:meth:`Ports.observed` returns its arrays in this order)."""
        return [(recorded_dtype(sel.type), sel.labels) for sel in self._spec.sel_observe
                if sel.type not in TEXT_TYPES]

    @property
    def observes_text(self) -> bool:
        """Whether String or Binary outputs are observed (:attr:`text_changes`)."""
        return any(sel.type in TEXT_TYPES for sel in self._spec.sel_observe)

    @property
    def text_changes(self) -> list[tuple[float, str, str]]:
        """``(t, label, text)`` of each change of an observed String (its text) or Binary (hex) in the
        last run, its first value included; kept after :meth:`close`."""
        return list(self._text_log)

    def observed(self, t: float) -> list[np.ndarray]:
        """The ``observe`` outputs now, grouped as :attr:`observe_groups` (reused arrays: copy to keep).

        String and Binary outputs are not returned: each change goes to the log and :attr:`text_changes`.
        """
        if self._final is not None and not self._initialized:      # ended by the FMU: where it stopped
            return [a.copy() for a in self._final[1]]
        if self._ports is None or not self._initialized:
            raise RuntimeError(f"FMUPlant {self.path.name}: observed() needs a running FMU (call reset())")
        return self._ports.observed(t)

    @property
    def sent_inputs(self):
        """``u -> what the FMU gets`` (:meth:`Ports.sent`), None for Float64 inputs only."""
        if all(sel.type in ("Real", "Float64") for sel in self._spec.sel_inputs):
            return None
        return lambda u: self._ports.sent(u)


def as_text(type_name: str, value) -> str:
    """A String as its text (FMI 2.0 gives bytes: UTF-8, undecodable bytes replaced), a Binary as hex."""
    if type_name == "String":
        return value.decode("utf-8", "replace") if isinstance(value, (bytes, bytearray)) else str(value)
    return bytes(value).hex()


def recorded_dtype(type_name: str):
    """The recorded dtype of an observed output: integers stay integers, never rounded through float."""
    if type_name in FLOAT_TYPES:
        return np.float64
    if type_name == "Boolean":
        return np.bool_
    return np.uint64 if type_name == "UInt64" else np.int64


class Ports:
    """Bound calls of one instance.  ``apply_u(t, u)``, ``read_states(t)``, ``read_drift(t)``, ``observed(t)``."""

    def __init__(self, plant, b, spec):
        self.plant, self.b, self.spec = plant, b, spec
        on_status = plant.on_status
        self.n_u = len(spec.inputs)
        self.y = np.empty(len(spec.states))
        self.f = np.empty(len(spec.drift))

        writes, convs = [], []
        for sel in spec.sel_inputs:
            call, buf, fname = b.typed_io("set", sel)
            view = np.ctypeslib.as_array(buf)
            convs.append(_IntegerWrite(plant, sel, view.dtype) if sel.type in INT_TYPES
                         else (lambda v, t=None: v != 0) if sel.type == "Boolean"
                         else (lambda v, t=None: v.astype(np.float32)) if sel.type == "Float32" else None)
            if not sel.direct:      # elements not driven keep their values after initialisation
                get, got, gname = b.typed_io("get", sel)
                s = get()
                if s:
                    plant.check_setup(s, gname, math.nan)
                view[:] = np.ctypeslib.as_array(got)
            writes.append((call, fname, view, np.array(sel.index, np.intp), np.array(sel.positions, np.intp)))
        self.fast_u = (len(writes) == 1 and spec.sel_inputs[0].direct and spec.sel_inputs[0].type in FLOAT_TYPES
                       and spec.sel_inputs[0].type != "Float32")
        self.writes = writes
        self._convs = convs
        #: Whether any input is not Float64 (what the FMU gets differs from ``u``: :meth:`sent`).
        self.converts = any(c is not None for c in convs)

        self.apply_u = self._writer(writes, convs, on_status)

        self.read_states, self.state_buffer = self._reader(spec.sel_states, self.y)
        self.read_drift, _ = self._reader(spec.sel_drift, self.f)

        self._obs = []      # one per numeric selection: the groups of the plant's observe_groups
        self._text = []
        self.text_log = plant._text_log = []       # a new run's (kept by the plant after close)
        for sel in spec.sel_observe:
            if sel.type in TEXT_TYPES:
                self._text.append((sel, [None] * len(sel.vrs)))
                continue
            call, buf, fname = b.typed_io("get", sel)
            self._obs.append((call, fname, np.ctypeslib.as_array(buf), np.array(sel.index, np.intp),
                              np.empty(len(sel.index), recorded_dtype(sel.type))))

    def _writer(self, writes, convs, on_status):
        """``apply_u(t, u)``: the plain Float64 paths (one direct view; views by index) need no conversion."""
        if not writes:
            return lambda t, u: None
        if self.fast_u:         # one Float64 selection in order: the buffer is u
            call, fname, view, _, _ = writes[0]

            def apply_u(t, u):
                view[:] = u
                s = call()
                if s:
                    on_status(s, fname, t)
        elif not self.converts:
            def apply_u(t, u):
                for call, fname, view, idx, pos in writes:
                    view[idx] = u[pos]
                    s = call()
                    if s:
                        on_status(s, fname, t)
        else:
            def apply_u(t, u):
                for (call, fname, view, idx, pos), conv in zip(writes, convs):
                    view[idx] = u[pos] if conv is None else conv(u[pos], t)
                    s = call()
                    if s:
                        on_status(s, fname, t)
        return apply_u

    def reached(self, me=None):
        """``(states, drift, observed)`` now, read without the status policy (the FMU is ending the run);
        None when a read is not OK.  ``me``: the model-exchange solver (its states are the solver's)."""
        spec = self.spec
        got = []
        for sel, n in ((spec.sel_states, len(spec.states)), (spec.sel_drift, len(spec.drift))):
            if sel is None:
                got.append(np.zeros(n))
                continue
            call, buf, _ = self.b.typed_io("get", sel)
            if call() > 1:      # worse than Warning
                return None
            got.append(np.array(np.ctypeslib.as_array(buf)[list(sel.index)], dtype=float))
        if me is not None and me.idx is not None:
            got[0] = np.array(me.v["x"][me.idx], dtype=float)
        observed = []
        for call, _, view, idx, values in self._obs:
            if call() > 1:
                return None
            observed.append(np.array(view[idx], dtype=values.dtype))
        return got[0], got[1], observed

    def sent(self, u: np.ndarray) -> np.ndarray:
        """What the FMU gets for ``u``, as floats (integers rounded and saturated, Booleans 0/1); no warning."""
        out = np.array(u, dtype=float)
        for (_, _, _, _, pos), conv in zip(self.writes, self._convs):
            if conv is not None:
                out[pos] = conv(out[pos])
        return out

    def _reader(self, sel, out):
        """``read(t) -> out`` for a real selection (None: nothing to read), and the raw buffer."""
        if sel is None:
            return (lambda t: out), None
        call, buf, fname = self.b.typed_io("get", sel)
        view = np.ctypeslib.as_array(buf)
        on_status = self.plant.on_status
        if sel.direct and view.dtype == out.dtype:
            def read(t):
                s = call()
                if s:
                    on_status(s, fname, t)
                return view
            return read, buf
        idx = np.array(sel.index, np.intp)

        def read(t):
            s = call()
            if s:
                on_status(s, fname, t)
            out[:] = view[idx]
            return out
        return read, buf

    def observed(self, t: float) -> list[np.ndarray]:
        """The observed numeric and Boolean outputs now, one array per group of :attr:`observe_groups`
        (reused: copy to keep); String/Binary changes go to the log."""
        out = []
        for call, fname, view, idx, values in self._obs:
            s = call()
            if s:
                self.plant.on_status(s, fname, t)
            values[:] = view[idx]
            out.append(values)
        for sel, last in self._text:
            try:
                now = self.b.get_text(sel.type, sel.vrs)
            except Exception as exc:        # fmpy's wrapper raised on a non-OK status
                self.plant.abort(f"reading {sel.type} outputs {', '.join(sel.labels)} at t={t:g} failed ({exc})")
            for i, value in enumerate(now):
                if value != last[i]:
                    last[i] = value
                    text = as_text(sel.type, value)
                    self.text_log.append((t, sel.labels[i], text))
                    self.plant.note(f"t={t:g}: {sel.labels[i]} = {text!r}")
        return out
