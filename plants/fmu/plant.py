"""An FMU (FMI 2.0 / 3.0, co-simulation or model exchange) behind the :class:`plants.Plant` contract.

Validated once, at construction (in the manner of python-control: check at
the boundary, run unchecked inside): the file, the archive, the model
description, the requested interface, every named variable, the binary for
this platform.  Every problem is a one-line :class:`ConfigError` naming the
file and the variable.  Names are resolved to value references once; the
FMI version and interface are chosen once (a :mod:`plants.fmu.binding` binding and a
step closure built for them), so :meth:`FMUPlant.step` has no version test
and makes no Python list: it copies ``u`` into a preallocated ctypes array,
calls the raw ctypes functions and returns a numpy view of the output array.

FMI status policy (docs/method.md §5): ``Warning`` is logged; ``Discard`` (or a
``terminateSimulation`` request) during a step raises
:class:`PlantTerminated` with the last successful time; ``Error`` frees the
instance (never ``terminate``) and raises :class:`RunError`; ``Fatal`` makes
no further call on the instance and raises :class:`RunError`.  In every case
the extraction folder is removed; ``reset()`` starts over with a fresh copy
and ``close()`` still works.

Model exchange: the plant integrates the FMU itself (:mod:`plants.fmu.model_exchange`,
fixed-step RK4 or Euler, the arithmetic of :class:`plants.FourStatePlant`;
time events stepped to, state events located).  Variables may be FMI 3.0
arrays or their elements (:mod:`plants.fmu.variables`); inputs and observed
outputs of any numeric or Boolean type (:mod:`plants.fmu.ports`).
"""

from __future__ import annotations

import logging
import math
import shutil
from itertools import count
from pathlib import Path
from typing import Sequence

import numpy as np

from lbkan_fmu.errors import ConfigError
from plants.fmu import binding as fmi
from plants.fmu.archive import extract_fmu
from plants.fmu.compiled import KernelPlans
from plants.fmu.model_exchange import ModelExchange
from plants.fmu.options import FMUPlantOptions
from plants.fmu.description import PlantSpec, fmu_info, format_fmu_info, read_description, validate
from plants.fmu.ports import Observing, Ports
from plants.fmu.status import StateSnapshots, StatusPolicy
from plants.fmu.state_map import mapped_step, state_map
from plants.fmu.structural import set_start_values

__all__ = ["FMUPlant", "FMUPlantOptions", "fmu_info", "format_fmu_info"]

log = logging.getLogger("plants.fmu.plant")
_instances = count(1)


class FMUPlant(StatusPolicy, StateSnapshots, Observing, KernelPlans):
    """An FMU as a plant: ``u`` -> the FMU's inputs, outputs = the named state variables.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    inputs : sequence of str, length n
        Input variables (causality ``input``, Real/Float64) receiving ``u``.
    states : sequence of str, length n
        Real/Float64 variables read as the plant outputs ``x``; their start
        values receive ``x0`` in :meth:`reset`.  For model exchange they must
        be continuous states (ModelStructure ``<Derivatives>``).
    drift : sequence of str, length n, optional
        Variables holding the true drift ``f(x)`` (for the metrics).
    options : FMUPlantOptions
        How it runs (:class:`plants.fmu.options.FMUPlantOptions`: interface,
        start values, solver, log, archive caps, ``t0``, observed outputs,
        ``x0`` parameters, event tolerance, state map).

    Attributes
    ----------
    input_names, output_names, drift_names : tuple of str
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    kind : str
        ``"cs"`` or ``"me"`` (resolved).
    model_identifier : str
    observe_names : tuple of str
        Element labels of the ``observe`` outputs.
    x0_default : str
        ``"fmu"`` when the measured outputs are calculated (the FMU's own
        initial state is the default), else ``"draw"``.
    event_times : list of float
        Model exchange: the located state events of the run.
    """

    def __init__(self, path, inputs: Sequence[str], states: Sequence[str], drift: Sequence[str] | None = None,
                 options: FMUPlantOptions = FMUPlantOptions()):
        o = options
        self._b = None
        self._dir: Path | None = None
        self._log_fh = None
        self._closed = False
        self._initialized = False
        self._stepper = self._not_ready
        self._last_problem: str | None = None
        self._ended: str | None = None
        self.path = Path(path)
        self.limits = o.limits
        self._me = None
        self._event_times: list[float] = []
        md, names = read_description(self.path, o.limits)
        spec = validate(self.path, md, names, inputs, states, drift, o.kind, o.start_values or {}, o.integrator,
                        o.n_substeps, o.observe, o.x0_parameters)
        t0, event_tolerance = o.t0, o.event_tolerance
        if not (isinstance(t0, (int, float)) and math.isfinite(t0)):
            raise ConfigError(f"FMU plant {self.path}: t0 must be a finite number, got {t0!r}")
        if not (isinstance(event_tolerance, (int, float)) and 0 < event_tolerance < math.inf):
            raise ConfigError(f"FMU plant {self.path}: event_tolerance must be a number > 0, got {event_tolerance!r}")
        self.event_tolerance = float(event_tolerance)
        self._ports: Ports | None = None
        self._spec: PlantSpec = spec
        self.t0 = float(t0)
        self.model_description = md
        self.fmi_version, self.kind, self.model_identifier = spec.fmi_version, spec.kind, spec.model_identifier
        self.input_names, self.output_names, self.drift_names = spec.inputs, spec.states, spec.drift
        self.observe_names = spec.observe
        self.x0_default = spec.x0_default
        self._state_map = state_map(self.path, len(spec.states), o.state_scale, o.state_offset)
        self.integrator, self.n_substeps = o.integrator, int(o.n_substeps)
        self.log_file = None if o.log_file is None else Path(o.log_file)
        self._binding_cls = fmi.binding_class(spec.fmi_version)
        try:
            if self.log_file is not None:
                try:
                    self._log_fh = open(self.log_file, "a", buffering=1, encoding="utf-8")
                except OSError as exc:
                    raise ConfigError(f"FMU plant {self.path}: cannot open log file {self.log_file} "
                                      f"({exc.strerror})") from None
            self._open()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ life cycle

    def _open(self) -> None:
        """Extract, load the binary and instantiate (at construction, and in reset after a failure)."""
        self._dir = extract_fmu(self.path, self.limits)
        name = f"{self.model_identifier}-{next(_instances)}"
        try:
            b = self._binding_cls(self.model_description, self.kind, self._dir, name)
        except Exception as exc:
            self._remove_dir()
            raise ConfigError(f"FMU {self.path}: cannot load its binary ({_one_line(exc)})") from None
        try:
            b.instantiate(self._log_fh is not None, self._on_fmu_log)
        except Exception as exc:
            b.unload()
            self._remove_dir()
            why = f": {self._last_problem}" if self._last_problem else ""
            raise ConfigError(f"FMU {self.path}: {_one_line(exc)}{why}") from None
        self._b = b
        self._initialized = False

    def reset(self, x0=None, *, t0: float | None = None) -> np.ndarray:
        """Initialise the FMU and return the initial outputs.

        Instantiates again if a previous run failed; otherwise terminates and
        resets the instance (``fmi2Reset``/``fmi3Reset``).  Applies
        ``start_values``, then ``x0`` to the states' start values, then runs
        the initialisation at ``t0`` (default: the constructor's).

        Parameters
        ----------
        x0 : array_like, shape (n,), optional
        t0 : float, optional

        Returns
        -------
        ndarray, shape (n,)
            A new array.
        """
        if self._closed:
            raise RuntimeError(f"FMUPlant {self.path.name}: reset() after close()")
        t0 = self.t0 if t0 is None else float(t0)
        x0 = None if x0 is None else self._checked_x0(x0)
        self._stepper = self._not_ready
        self._ended = None
        self._event_times = []
        self._final = None
        if self._b is None:
            self._open()
        b, check = self._b, self.check_setup
        self._last_problem = None
        if self._initialized:
            self._initialized = False
            check(b.terminate(), b.name("terminate"), t0)
            check(b.reset(), b.name("reset"), t0)
        set_start_values(self, b, self._spec.start_groups, t0)
        if x0 is not None and x0.size:
            x0_sel = self._spec.sel_x0
            check(*b.set_values(x0_sel.type, x0_sel.vrs, self._fmu_units(x0, x0_sel)), t0)
        check(*b.enter_initialization(t0), t0)
        check(b.exit_initialization(), b.name("exit_init"), t0)
        self._initialized = True
        self._ports = ports = Ports(self, b, self._spec)
        if self.kind == "me":   # once per run, not per step
            self._me = ModelExchange(self, b, t0)
            self._stepper = self._me.step
            y0 = self._me.outputs()
        else:
            self._stepper = self._make_cs_step(b, ports)
            y0 = ports.read_states(t0)
        if self._state_map is not None:
            self._stepper = mapped_step(self._stepper, *self._state_map)
            return self._state_map[0] * y0 + self._state_map[1]
        return np.array(y0, copy=True)

    def _fmu_units(self, x0: np.ndarray, sel) -> list[float]:
        """x(0) as the FMU takes it: the values of ``sel``'s variables (whole arrays, row-major).

        ``y0 = (x0 − state_offset) / state_scale`` (the state map inverted).
        """
        y0 = x0 if self._state_map is None else (x0 - self._state_map[1]) / self._state_map[0]
        values = np.array(self._spec.x0_base, dtype=float)   # elements not given keep their start values
        values[list(sel.index)] = y0
        return values.tolist()

    def _checked_x0(self, x0) -> np.ndarray:
        x = np.array(x0, dtype=float, copy=True).reshape(-1)
        if x.shape != (len(self.output_names),) or not np.all(np.isfinite(x)):
            raise ConfigError(f"FMU plant {self.path}: x0 must be {len(self.output_names)} finite numbers for "
                              f"{', '.join(self.output_names)}, got {np.asarray(x0).tolist()}")
        if self._spec.x0_problem:
            raise ConfigError(f"FMU plant {self.path}: {self._spec.x0_problem}")
        return x

    def step(self, t: float, h: float, u: np.ndarray) -> np.ndarray:
        """Advance from ``t`` to ``t + h`` with ``u`` (shape (n,)) held; return the outputs (shape (n,)).

        The returned array is reused by the next step.  Raises
        :class:`PlantTerminated` or :class:`RunError` as the module docstring
        says, and ``RuntimeError`` before :meth:`reset` or after :meth:`close`.
        """
        return self._stepper(t, h, u)

    def _make_cs_step(self, b, ports: Ports):
        """The co-simulation step: raw calls with preallocated buffers, statuses tested as ints."""
        do_step = b.do_step()
        on_status = self.on_status
        step_name = b.name("do_step")
        read = ports.read_states
        if ports.fast_u:    # one real selection in order: the hot path of the closed loop, inlined
            call, set_name, u_view, _, _ = ports.writes[0]

            def step(t, h, u):
                u_view[:] = u
                s = call()
                if s:
                    on_status(s, set_name, t)
                s = do_step(t, h)
                if s:
                    on_status(s, step_name, t, from_step=True)
                return read(t + h)
            return step
        apply_u = ports.apply_u

        def step(t, h, u):
            apply_u(t, u)
            s = do_step(t, h)
            if s:
                on_status(s, step_name, t, from_step=True)
            return read(t + h)
        return step

    def drift(self, y=None) -> np.ndarray | None:
        """The drift variables' current values (shape (n,), a new array), or None if none were named.

        ``y`` is ignored: the FMU reports ``f`` at its own current state.
        """
        if not self.drift_names:
            return None
        if self._final is not None and not self._initialized:     # ended by the FMU: f where it stopped
            return self._final[0].copy()
        if not self._initialized or self._ports is None:
            raise RuntimeError(f"FMUPlant {self.path.name}: drift() needs a running FMU (call reset())")
        f = np.array(self._ports.read_drift(math.nan), copy=True)
        return f if self._state_map is None else f * self._state_map[0]     # f_x = S f_y

    @property
    def spec(self) -> PlantSpec:
        """The validated variables and capabilities (:class:`plants.fmu.description.PlantSpec`)."""
        return self._spec

    @property
    def ports(self) -> Ports | None:
        """The run's typed reads and writes (:class:`plants.fmu.ports.Ports`); None outside a run."""
        return self._ports

    @property
    def solver(self) -> ModelExchange | None:
        """Model exchange: the run's solver (:class:`plants.fmu.model_exchange.ModelExchange`); else None."""
        return self._me

    @property
    def has_drift(self) -> bool:
        """Whether :meth:`drift` tells ``f`` (``drift`` variables were named)."""
        return bool(self.drift_names)

    # ------------------------------------------------------------ optional plant methods (plants.protocol)
    # observe_groups, observed, sent_inputs, text_changes: plants.fmu.ports.Observing;
    # compiled_unfit, kernel_plan (the compiled loops' seam): plants.fmu.compiled.KernelPlans

    @property
    def event_times(self) -> list[float]:
        """Model exchange: the state events located in this run (s); empty for co-simulation."""
        return list(self._me.event_times) if self._me is not None else list(self._event_times)

    def close(self) -> None:
        """Terminate and free the instance, remove the extraction folder; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stepper = self._not_ready
        try:
            self._release("ok")
        finally:
            if self._log_fh is not None:
                self._log_fh.close()
                self._log_fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        # A safety net only (close() forgotten); never raise from a finaliser.
        try:
            if not getattr(self, "_closed", True):
                self.close()
        except Exception:
            pass

    def _release(self, how: str) -> None:
        """Let go of the instance: ``"ok"`` terminate + free, ``"error"`` free only, ``"fatal"`` no call."""
        b, self._b = self._b, None
        initialized, self._initialized = self._initialized, False
        if self._me is not None:    # kept for the summary after the run ends
            self._event_times = list(self._me.event_times)
        self._me = None
        self._ports = None
        try:
            if b is not None:
                if how == "fatal":
                    b.abandon()
                else:
                    if how == "ok" and initialized:
                        s = b.terminate()
                        if s > fmi.WARNING:
                            log.warning("FMU %s: %s returned %s while closing", self.path, b.name("terminate"),
                                        fmi.LABELS.get(s, s))
                    b.free()
        finally:
            self._remove_dir()

    def _remove_dir(self) -> None:
        d, self._dir = self._dir, None
        if d is not None:
            shutil.rmtree(d, ignore_errors=True)

    def _not_ready(self, t, h, u):
        if self._closed:
            what = "after close()"
        elif self._ended:
            what = f"after the run ended ({self._ended}); call reset() to start a new one"
        else:
            what = "before reset()"
        raise RuntimeError(f"FMUPlant {self.path.name}: step() {what}")


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
