"""A controller FMU (``lbkan-fmu fmu export``) behind the controller contract of :mod:`lbkan_fmu.protocol`.

``[controller] kind = "fmu"`` runs the exported C controller inside our own
master.  One :meth:`FMUController.step` is what a master that sets inputs
before reading outputs does with the FMU: set ``x``, ``xd``, ``xd_dot``; read
``u`` and ``phi_hat`` (a direct feed-through: ``u_k`` from ``x_k``); ``doStep``
from ``t_k`` (``θ̂`` advances with the error at ``t_k``); read ``theta_norm``
and ``theta``.  So a run with the FMU equals a run with the Python
controller of the same ``θ̂(0)`` (docs/guide/export.md; ``tests/test_export_runs.py``).

The input map, the actuator limits and the freeze rule also run inside the
FMU (its ``u`` is the applied input, ``v`` the law's value, ``clipped`` the
channels cut).  Behind :class:`lbkan_fmu.actuation_kernels.ActuatedController`
(a scenario with ``[plant] u_min`` …) :meth:`FMUController.step_actuated` sets
the FMU's tunable limits, scale, offset and ``freeze_saturated`` from the
scenario and reads ``v`` and ``clipped`` back; a full ``input_matrix`` must be
the one the FMU was exported with.  Without those keys the FMU's exported
defaults apply.  The FMU's state map is set to the identity: our plants
already hand the controller the mapped state.

``θ̂`` lives inside the FMU: :meth:`get_params` reads its ``theta``
variable; :meth:`set_params` and ``reset(theta0)`` set the fixed parameter
``theta0`` and re-initialise the FMU, which also zeroes an LSTM's
recurrent state (the Python controller keeps it in ``set_params``).
Any FMI status worse than Warning is a :class:`RunError` naming the FMU, the
call, the time and the FMU's last message.
"""

from __future__ import annotations

import logging
import shutil
from itertools import count
from pathlib import Path

import numpy as np

from lbkan_fmu.errors import ConfigError, RunError
from lbkan_fmu.protocol import Sample
from plants.fmu import binding as fmi
from plants.fmu.archive import ArchiveLimits, extract_fmu
from plants.fmu.description import read_description
from plants.fmu.variables import Element, Resolver, Selection, select, structural_values

log = logging.getLogger("cosim.run.controller_fmu")
_instances = count(1)
#: The variables an exported controller has (fmus/export/spec.py), in the order they are moved.
INPUTS, OUTPUTS, AFTER_STEP, START = (("x", "xd", "xd_dot"), ("u", "phi_hat", "v", "clipped"),
                                      ("theta_norm", "theta"), "theta0")
#: Tunable per-channel parameters: the scenario's actuation (set by step_actuated), the state map (identity here).
LIMITS, STATE_MAP = ("u_min", "u_max", "input_offset"), ("state_scale", "state_offset")


#: The FMI types of an exported controller's real variables (FMI 2.0, FMI 3.0).
_REALS = ("Real", "Float64")


def real_elements(path: Path, res: Resolver, name: str, required: bool = True) -> list[Element]:
    """The values of the Real/Float64 variable ``name``, through the plant's resolver ``res``
    (:meth:`plants.fmu.variables.Resolver.whole`): FMI 2.0 scalars ``name[1] …`` (a matrix:
    ``name[1,1] …``, row-major), or the elements of one FMI 3.0 array.
    """
    els = [e for e in res.whole(name) if e.var.type in _REALS]
    if not els and required:
        raise ConfigError(f"controller FMU {path}: no variable {name!r}; is it an FMU of `lbkan-fmu fmu export`?")
    return els


class FMUController:
    """An exported controller FMU as a :class:`lbkan_fmu.protocol.Controller`.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (co-simulation, FMI 2.0 or 3.0).
    step : float
        The communication step (the FMU refuses any but its design step).
    t0 : float
        Start time of the runs.
    log_file : path-like, optional
        Where the FMU's log messages go (``loggingOn`` is then true).
    limits : ArchiveLimits
    """

    def __init__(self, path, step: float, t0: float = 0.0, log_file=None, limits: ArchiveLimits = ArchiveLimits()):
        self.path = Path(path)
        self.dt, self.t0 = float(step), float(t0)
        self._b = None
        self._dir = None
        self._log_fh = None
        self._last_problem = ""
        md, _ = read_description(self.path, limits)
        if md.coSimulation is None:
            raise ConfigError(f"controller FMU {self.path} has no co-simulation interface")
        design = getattr(md.defaultExperiment, "stepSize", None)
        if design is not None and abs(float(design) - self.dt) > 1e-9 * float(design):
            raise ConfigError(f"controller FMU {self.path} was exported for the step {float(design):g} s, the "
                              f"scenario's [run] step is {self.dt:g} s (export it again with this scenario)")
        self.fmi_version = "2.0" if md.fmiVersion == "2.0" else "3.0"
        self.name = md.coSimulation.modelIdentifier
        res = Resolver(self.path, md, structural_values(md, {}))
        els = {k: real_elements(self.path, res, k)
               for k in (*INPUTS, *OUTPUTS, *AFTER_STEP, START, *LIMITS, *STATE_MAP)}
        els.update({k: real_elements(self.path, res, k, False) for k in ("input_scale", "input_matrix_inverse")})
        self._elements, self._shape = els, res.shape
        self._bools = {v.name: v.valueReference for v in md.modelVariables if v.type == "Boolean"}
        self.n = len(els["x"])
        self.p = len(els["theta"])
        if any(len(els[k]) != self.n for k in (*INPUTS, *OUTPUTS, *LIMITS, *STATE_MAP)) \
                or len(els["theta_norm"]) != 1 or "freeze_saturated" not in self._bools \
                or len(els[START]) != self.p:
            raise ConfigError(f"controller FMU {self.path}: x, xd, xd_dot, u, phi_hat, v, clipped, the limits must "
                              "have one size, theta0 the size of theta, and freeze_saturated exist (export it "
                              "again with this version)")
        io = {k: self._selection(*group) for k, group in
              (("set_in", INPUTS), ("get_out", OUTPUTS), ("get_after", AFTER_STEP), ("set_theta0", (START,)))}
        try:
            if log_file is not None:
                self._log_fh = open(log_file, "a", buffering=1, encoding="utf-8")
            self._dir = extract_fmu(self.path, limits)
            self._b = fmi.binding_class(self.fmi_version)(md, "cs", self._dir, f"{self.name}-{next(_instances)}")
            self._b.instantiate(self._log_fh is not None, self._on_log)
        except OSError as exc:
            self.close()
            raise ConfigError(f"controller FMU {self.path}: {exc}") from None
        except Exception as exc:
            self.close()
            raise ConfigError(f"controller FMU {self.path}: cannot load or instantiate it ({exc})") from None
        self._io = {k: self._b.typed_io(k[:3], sel) for k, sel in io.items()}
        self._do_step = self._b.do_step()
        n = self.n
        self._vin = np.frombuffer(self._io["set_in"][1], dtype=float)
        out = np.frombuffer(self._io["get_out"][1], dtype=float)
        self._u, self._phi, self._v, self._clipped = out[:n], out[n:2 * n], out[2 * n:3 * n], out[3 * n:]
        self._applied = None
        after = np.frombuffer(self._io["get_after"][1], dtype=float)
        self._tn, self._theta = after[:1], after[1:]
        self._theta0 = None
        self._ready = self._stepped = self._initialized = False
        self.theta_norm = float("nan")

    def _selection(self, *names) -> Selection:
        """The variables ``names`` as one :class:`plants.fmu.variables.Selection` (moved in one call), their
        values in order in the buffer (a controller FMU's variables share no value reference)."""
        sel, = select([e for name in names for e in self._elements[name]], self._shape)
        if not sel.direct:
            raise ConfigError(f"controller FMU {self.path}: {', '.join(names)} share value references (export "
                              "it again with this version)")
        return sel

    def _on_log(self, status: int, category: str, message: str) -> None:
        if status >= fmi.DISCARD:
            self._last_problem = message
        if self._log_fh is not None:
            self._log_fh.write(f"[{fmi.LABELS.get(status, status)}] {category}: {message}\n")

    def _check(self, status: int, call: str, t: float) -> None:
        if status == fmi.OK:
            return
        if status == fmi.WARNING:
            log.warning("controller FMU %s: %s returned Warning at t=%g", self.path, call, t)
            return
        why = f" ({self._last_problem})" if self._last_problem else ""
        raise RunError(f"controller FMU {self.path}: {call} returned {fmi.LABELS.get(status, status)} "
                       f"at t={t:g}{why}")

    def _io_call(self, key: str, t: float) -> None:
        call, _, fname = self._io[key]
        self._check(call(), fname, t)

    # ------------------------------------------------------------ the contract

    def reset(self, theta0=None) -> None:
        """(Re-)initialise the FMU at ``t0``: ``θ̂ = θ̂(0)`` (``theta0`` replaces it for this and later resets)."""
        if self._b is None:
            raise RuntimeError(f"{self.name}: reset() after close()")
        if theta0 is not None:
            self._theta0 = self._checked(theta0)
        b = self._b
        if self._initialized:
            self._check(b.reset(), b.name("reset"), self.t0)
        self._check(*b.enter_initialization(self.t0), self.t0)
        if self._theta0 is not None:
            np.frombuffer(self._io["set_theta0"][1], dtype=float)[:] = self._theta0
            self._io_call("set_theta0", self.t0)
        self._set(STATE_MAP, np.r_[np.ones(self.n), np.zeros(self.n)], self.t0)
        self._check(b.exit_initialization(), b.name("exit_init"), self.t0)
        self._initialized = self._ready = True
        self._applied = None        # a reset returns the tunables to the FMU's start values
        self._stepped = False
        self._io_call("get_after", self.t0)
        self.theta_norm = float(self._tn[0])

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        n, v = self.n, self._vin
        v[:n], v[n:2 * n], v[2 * n:] = x, xd, xd_dot
        self._io_call("set_in", t)
        self._io_call("get_out", t)
        self._check(self._do_step(t, self.dt), self._b.name("do_step"), t)
        self._io_call("get_after", t)
        self.theta_norm = float(self._tn[0])
        self._stepped = True
        return self._u

    def step_actuated(self, t, x, xd, xd_dot, params, u, clipped, counts) -> np.ndarray:
        """:meth:`step` with the scenario's input map and limits ``params``; fills ``u``, ``clipped``, ``counts``.

        The contract of :func:`lbkan_fmu.lyapunov.lb_step_actuated` as
        :class:`lbkan_fmu.actuation_kernels.ActuatedController` calls it;
        returns the law's ``v`` (the FMU does the map, the limits and the freeze rule).
        """
        if self._applied is not params:
            self._apply(params, t)
        self.step(t, x, xd, xd_dot)
        u[:] = self._u
        clipped[:] = self._clipped != 0.0
        c = int(np.count_nonzero(clipped))
        if c:
            counts[:-1] += clipped
            counts[-1] += 1
        return self._v

    def _apply(self, params, t: float) -> None:
        """Set the FMU's tunable actuation to ``params`` (an :class:`lbkan_fmu.actuation.ActuationParams`)."""
        from lbkan_fmu.actuation import MAP_FULL

        full, has_binv = params.mode == MAP_FULL, bool(self._elements["input_matrix_inverse"])
        if full != has_binv:
            raise ConfigError(f"controller FMU {self.path} was exported with "
                              f"{'a full' if has_binv else 'no full'} input_matrix, the scenario has "
                              f"{'one' if full else 'none'} (export it again with this scenario)")
        if full:
            call, buf, fname = self._b.typed_io("get", self._selection("input_matrix_inverse"))
            self._check(call(), fname, t)
            if not np.array_equal(np.frombuffer(buf, dtype=float), params.binv.ravel()):
                raise ConfigError(f"controller FMU {self.path}: its input_matrix_inverse is not the scenario's "
                                  "B^-1 (export it again with this scenario)")
        else:
            self._set(("input_scale",), params.scale, t)
        self._set(LIMITS, np.r_[params.lo, params.hi, params.offset], t)
        status, fname = self._b.set_values("Boolean", [self._bools["freeze_saturated"]], [bool(params.freeze)])
        self._check(status, fname, t)
        self._applied = params

    def _set(self, names, values, t: float) -> None:
        """Set the Real/Float64 variables ``names`` (each n values) to ``values`` (flat)."""
        sel = self._selection(*names)
        status, fname = self._b.set_values(sel.type, sel.vrs, [float(v) for v in values])
        self._check(status, fname, t)

    @property
    def phi_hat(self):
        return self._phi if self._stepped else None

    @property
    def sample(self) -> Sample:
        return Sample(self.phi_hat, self.theta_norm, self._theta, np.empty((2, 0)))

    def _checked(self, theta) -> np.ndarray:
        theta = np.array(theta, dtype=float, copy=True)
        if theta.shape != (self.p,):
            raise ConfigError(f"{self.name}: parameters must have shape ({self.p},), got {theta.shape}")
        return theta

    def get_params(self) -> np.ndarray:
        """``θ̂`` now (after :meth:`close`: as read after the last step)."""
        if self._b is not None:
            self._io_call("get_after", self.t0)
        return self._theta.copy()

    def set_params(self, theta) -> None:
        """Continue from ``theta``: re-initialises the FMU with ``theta0 = theta`` (module docstring)."""
        theta = self._checked(theta)
        keep = self._theta0
        self.reset(theta)
        self._theta0 = keep

    def close(self) -> None:
        """Terminate and free the instance, remove the extraction folder; idempotent."""
        b, self._b = self._b, None
        self._ready = False
        try:
            if b is not None and b.c:
                if self._initialized:
                    b.terminate()
                b.free()
            elif b is not None:
                b.unload()
        finally:
            if self._dir is not None:
                shutil.rmtree(self._dir, ignore_errors=True)
                self._dir = None
            if self._log_fh is not None:
                self._log_fh.close()
                self._log_fh = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
