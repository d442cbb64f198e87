"""What an exported controller FMU is made of: :class:`ExportSpec` and its variable table.

One :class:`ExportSpec` (network, ``θ̂(0)``, gains, design step, FMI version)
produces the C configuration header, ``modelDescription.xml`` and the build
script (:mod:`fmus.export.generate`), so the binary and its description
agree by construction.

Value references (:meth:`ExportSpec.vr_starts`): group ``g`` (those of
``fmus/export/c/controller.h``) starts at ``VR_BASE · g``, or just after the
previous group's last reference when that one reaches further (an FMI 2.0
``θ̂`` of 100 000 parameters or more), so no two variables share a reference.
A variable (an FMI 3.0 array or a scalar) is its group's start; element
``i = 1, 2, …`` of an FMI 2.0 array is ``start + i`` (scalars named ``x[1] …
x[n]``, structured naming convention).  Small exports keep the references
``VR_BASE · g (+ i)`` they always had.

``θ̂`` is visible as ``theta`` (local, read-only: it changes at every
``doStep``) and starts from the fixed parameter ``theta0`` (start value: the
exported ``θ̂(0)``), which a master may set before initialisation: a warm
start without re-exporting.

The input map and the actuator limits (:mod:`lbkan_fmu.actuation`) are the
scenario's at export time: the map's kind (none, diagonal, full ``B``) and
``B⁻¹`` are compiled in; ``u_min``, ``u_max``, ``input_scale``,
``input_offset`` and ``freeze_saturated`` are tunable with those defaults,
``input_matrix_inverse`` is a fixed parameter.  ``state_scale`` /
``state_offset`` map what the FMU receives as ``x`` (a plant's own outputs)
into the controller's state, as ``[plant] state_scale`` does for a plant FMU.
"""

from __future__ import annotations

import hashlib
import math
import uuid
from dataclasses import dataclass, field

import numpy as np

from lbkan_fmu.actuation import MAP_FULL, Actuation
from lbkan_fmu.controller import LawGains
from lbkan_fmu.errors import ConfigError
from lbkan_fmu import registry

#: Network kind → C file of its kernels and the controller name used in messages (the exportable
#: kinds of :mod:`lbkan_fmu.registry`).
NETWORK_SOURCES = {k.kernel: k.c_source for k in registry.KINDS if k.exportable}
NETWORK_NAMES = {k.kernel: k.name for k in registry.KINDS if k.exportable}
#: Group ``g`` starts at ``VR_BASE * g`` unless the group before reaches it (:meth:`ExportSpec.vr_starts`).
VR_BASE = 100000
#: The variable groups, in the order of their value references: a variable's group is its name's
#: index here, and the C side's ``G_<NAME>`` enum (``model_config.h``) is generated from this tuple.
GROUPS = ("time", "x", "xd", "xd_dot", "u", "phi_hat", "theta_norm", "k_e", "k_s", "gamma", "theta_bar",
          "adapt", "u_min", "u_max", "input_scale", "input_offset", "theta0", "theta", "v", "clipped",
          "freeze_saturated", "input_matrix_inverse", "state_scale", "state_offset")
N_GROUPS = len(GROUPS)


@dataclass(frozen=True)
class Variable:
    """One controller variable: ``size`` is 1 (scalar) or n (array); ``start`` per element.

    ``name`` is one of :data:`GROUPS`; its index there is the variable's ``group``.
    """

    name: str
    causality: str
    variability: str
    description: str
    size: int = 1
    start: tuple = ()
    boolean: bool = False
    cols: int = 0           # a matrix (row-major): FMI 2.0 names its scalars name[r,c]

    @property
    def group(self) -> int:
        return GROUPS.index(self.name)


@dataclass(frozen=True)
class ExportSpec:
    """A controller to export.

    Parameters
    ----------
    network
        A network description (:class:`lbkan_fmu.KAN`, ``DNN`` or ``LSTM``).
    theta0 : ndarray, shape (network.num_params,)
        ``θ̂(0)``, compiled into the FMU (``fmi2Reset`` returns to it).
    gains : LawGains
        Start values of the tunable ``k_e``, ``k_s``, ``gamma``, ``theta_bar``.
    step : float
        The design step: θ̂ is integrated over it by forward Euler; ``doStep``
        refuses any other communication step.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    name : str
        ``modelIdentifier`` (default ``<controller>_controller``).
    actuation : lbkan_fmu.actuation.Actuation, optional
        The input map, limits and ``adapt_saturated`` (default: none, ``u = v``).
    state_scale, state_offset : tuple of float, optional
        Defaults of the state map ``x = state_scale · x_in + state_offset`` (n values; default 1, 0).
    """

    network: object
    theta0: np.ndarray = field(compare=False)
    gains: LawGains
    step: float
    fmi_version: str = "2.0"
    name: str = ""
    actuation: Actuation | None = None
    state_scale: tuple = ()
    state_offset: tuple = ()

    def __post_init__(self):
        kind = getattr(self.network, "kind", None)
        if kind not in NETWORK_SOURCES:
            raise ConfigError(f"cannot export a controller without a Lyapunov-based network (got {self.network!r})")
        theta0 = np.array(self.theta0, dtype=float)
        if theta0.shape != (self.network.num_params,) or not np.all(np.isfinite(theta0)):
            raise ConfigError(f"theta0 must be {self.network.num_params} finite numbers, got shape {theta0.shape}")
        if self.fmi_version not in ("2.0", "3.0"):
            raise ConfigError(f"FMI version must be 2.0 or 3.0, got {self.fmi_version!r}")
        if not (self.step > 0 and math.isfinite(self.step)):
            raise ConfigError(f"design step must be > 0, got {self.step}")
        if not 1 <= self.n <= 99:
            raise ConfigError(f"the exported controller supports 1 to 99 states, got {self.n}")
        act = self.actuation if self.actuation is not None else Actuation(self.n)
        if act.n_u != self.n:
            raise ConfigError(f"the exported controller drives one input per state ({self.n}), the input map "
                              f"has {act.n_u}")
        act.params                  # checked here: a bad map is a ConfigError before any C is written
        for key, default in (("state_scale", 1.0), ("state_offset", 0.0)):
            values = tuple(float(v) for v in getattr(self, key)) or (default,)
            if len(values) == 1:
                values *= self.n
            if len(values) != self.n or not all(math.isfinite(v) for v in values):
                raise ConfigError(f"{key}: expected 1 or {self.n} finite values, got {len(values)}")
            object.__setattr__(self, key, values)
        object.__setattr__(self, "actuation", act)
        object.__setattr__(self, "theta0", theta0)
        object.__setattr__(self, "name", self.name or f"{self.controller}_controller")

    @classmethod
    def from_controller(cls, ctrl, fmi_version: str = "2.0", name: str = "", **maps) -> "ExportSpec":
        """The spec of a :class:`lbkan_fmu.controller.LyapunovController` as it is now (its current ``θ̂``);
        ``maps``: ``actuation``, ``state_scale``, ``state_offset``."""
        return cls(ctrl.network, ctrl.get_params(), ctrl.gains, ctrl.dt, fmi_version, name, **maps)

    @property
    def full_map(self) -> bool:
        """A full ``input_matrix``: ``u = B⁻¹ v + o``, every ``u_i`` mixes every ``v_j``."""
        return self.actuation.params.mode == MAP_FULL

    @property
    def n(self) -> int:
        return int(self.network.widths[0])

    @property
    def controller(self) -> str:
        return NETWORK_NAMES[self.network.kind]

    @property
    def fmi_major(self) -> int:
        return int(self.fmi_version[0])

    def variables(self) -> list[Variable]:
        """All variables in modelDescription order."""
        n, g = self.n, self.gains
        vec = lambda name, caus, var, text, start=(0.0,): Variable(name, caus, var, text, n, start * n)
        tun = lambda name, text, start, **kw: Variable(name, "parameter", "tunable", text, 1, (start,), **kw)
        out = [] if self.fmi_major == 2 else [
            Variable("time", "independent", "continuous", "simulation time")]
        p = self.actuation.params
        tup = lambda a: tuple(float(v) for v in a)
        out += [
            vec("x", "input", "continuous", "measured state, in the plant's units (mapped by state_scale, "
                "state_offset)"),
            vec("xd", "input", "continuous", "desired state at the current communication point"),
            vec("xd_dot", "input", "continuous", "derivative of the desired state"),
            vec("u", "output", "continuous", "the input to apply: the law's v through the input map, clipped "
                "to [u_min, u_max]", ()),
            vec("phi_hat", "output", "continuous", "the network's estimate of the drift f(x)", ()),
            Variable("theta_norm", "output", "discrete", "norm of the parameter vector theta"),
            tun("k_e", "feedback gain", g.k_e),
            tun("k_s", "sliding gain", g.k_s),
            tun("gamma", "adaptation gain (Gamma = gamma I)", g.gamma),
            tun("theta_bar", "radius of the projection ball", g.theta_bar),
            tun("adapt", "true: theta adapts at every doStep; false: theta frozen", True, boolean=True),
            Variable("u_min", "parameter", "tunable", "lower actuator limit", n, tup(p.lo)),
            Variable("u_max", "parameter", "tunable", "upper actuator limit", n, tup(p.hi)),
        ]
        if not self.full_map:
            out.append(Variable("input_scale", "parameter", "tunable", "input map u = input_scale*v + "
                                "input_offset (1/B_ii)", n, tup(p.scale)))
        out += [
            Variable("input_offset", "parameter", "tunable", "offset of the input map", n, tup(p.offset)),
            Variable("theta0", "parameter", "fixed", "initial parameter vector theta(0)",
                     self.network.num_params, tup(self.theta0)),
            Variable("theta", "local", "discrete", "current parameter vector theta (adapted by doStep)",
                     self.network.num_params),
            vec("v", "output", "continuous", "the law's v = -phi_hat - k_e e - k_s sgn(e) + xd_dot", ()),
            vec("clipped", "output", "continuous", "1 where the limits cut u (it lay strictly outside), else 0",
                ()),
            tun("freeze_saturated", "true (adapt_saturated = freeze): clipped channels are left out of the "
                "update (a full input matrix: no update while any is clipped); false: continue", p.freeze,
                boolean=True),
        ]
        if self.full_map:
            out.append(Variable("input_matrix_inverse", "parameter", "fixed", "B^-1 of u = B^-1 v + "
                                "input_offset (row-major)", n * n, tup(p.binv.ravel()), cols=n))
        out += [
            Variable("state_scale", "parameter", "tunable", "state map x = state_scale*x_in + state_offset",
                     n, self.state_scale),
            Variable("state_offset", "parameter", "tunable", "see state_scale", n, self.state_offset),
        ]
        return out

    def vr_starts(self) -> tuple[int, ...]:
        """The first value reference of each of the ``N_GROUPS`` groups (absent groups included), increasing.

        Group ``g`` starts at ``VR_BASE * g``, or at the reference after the
        previous group's last one if that is further: an FMI 2.0 array takes
        ``start + 1 … start + size``, a scalar or an FMI 3.0 array only
        ``start``.  So references never overlap, whatever the network's size,
        and the C side finds a reference's group by the same table.
        """
        sizes = {v.group: v.size for v in self.variables()}
        starts, end = [], -1        # end: the last reference taken so far
        for g in range(N_GROUPS):
            start = max(VR_BASE * g, end + 1)
            starts.append(start)
            size = sizes.get(g, 0)
            end = start + size if self.fmi_major == 2 and size > 1 else start
        return tuple(starts)

    def scalars(self) -> list[tuple[Variable, int, str, int]]:
        """FMI 2.0 view: ``(variable, element, name, vr)`` per scalar, element 0-based."""
        rows, starts = [], self.vr_starts()
        for v in self.variables():
            base = starts[v.group]
            if v.size == 1:
                rows.append((v, 0, v.name, base))
            else:
                index = (lambda i: f"{i // v.cols + 1},{i % v.cols + 1}") if v.cols else (lambda i: f"{i + 1}")
                rows += [(v, i, f"{v.name}[{index(i)}]", base + i + 1) for i in range(v.size)]
        return rows

    def token(self) -> str:
        """A GUID that changes with the interface, the network, ``θ̂(0)`` and the defaults."""
        digest = hashlib.sha256(repr((self.fmi_version, self.name, self.network, self.gains, self.step,
                                      self.variables())).encode())
        digest.update(self.theta0.tobytes())
        return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"lbkan-fmu/export/{digest.hexdigest()}")) + "}"
