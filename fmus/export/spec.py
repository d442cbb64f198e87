"""What an exported controller FMU is made of: :class:`ExportSpec` and its variable table.

One :class:`ExportSpec` (network, ``θ̂(0)``, gains, design step, FMI version)
produces the C configuration header, ``modelDescription.xml`` and the build
script (:mod:`fmus.export.generate`), so the binary and its description
agree by construction.

Value references: ``VR_BASE · group`` for a variable (an FMI 3.0 array or a
scalar), ``VR_BASE · group + i`` for element ``i = 1, 2, …`` of an array in
FMI 2.0, where the scalars are named ``x[1] … x[n]`` (structured naming
convention).  The groups are those of ``fmus/export/c/controller.h``.

``θ̂`` is visible as ``theta`` (local, read-only: it changes at every
``doStep``) and starts from the fixed parameter ``theta0`` (start value: the
exported ``θ̂(0)``), which a master may set before initialisation: a warm
start without re-exporting.
"""

from __future__ import annotations

import hashlib
import math
import uuid
from dataclasses import dataclass, field

import numpy as np

from lbkan_fmu.controller import LawGains
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM

#: Network kind → C file of its kernels and the controller name used in messages.
NETWORK_SOURCES = {KIND_KAN: "kan.c", KIND_DNN: "dnn.c", KIND_LSTM: "lstm.c"}
NETWORK_NAMES = {KIND_KAN: "lbkan", KIND_DNN: "lbdnn", KIND_LSTM: "lblstm"}
#: Value references are ``VR_BASE * group (+ element)`` (as ``controller.h``).
VR_BASE = 100000


@dataclass(frozen=True)
class Variable:
    """One controller variable: ``size`` is 1 (scalar) or n (array); ``start`` per element."""

    name: str
    group: int
    causality: str
    variability: str
    description: str
    size: int = 1
    start: tuple = ()
    boolean: bool = False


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
    """

    network: object
    theta0: np.ndarray = field(compare=False)
    gains: LawGains
    step: float
    fmi_version: str = "2.0"
    name: str = ""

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
        object.__setattr__(self, "theta0", theta0)
        object.__setattr__(self, "name", self.name or f"{self.controller}_controller")

    @classmethod
    def from_controller(cls, ctrl, fmi_version: str = "2.0", name: str = "") -> "ExportSpec":
        """The spec of a :class:`lbkan_fmu.controller.LyapunovController` as it is now (its current ``θ̂``)."""
        return cls(ctrl.network, ctrl.get_params(), ctrl.gains, ctrl.dt, fmi_version, name)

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
        inf = math.inf
        vec = lambda name, grp, caus, var, text, start=(0.0,): Variable(name, grp, caus, var, text, n, start * n)
        tun = lambda name, grp, text, start, **kw: Variable(name, grp, "parameter", "tunable", text, 1, (start,),
                                                            **kw)
        out = [] if self.fmi_major == 2 else [
            Variable("time", 0, "independent", "continuous", "simulation time")]
        out += [
            vec("x", 1, "input", "continuous", "measured state (mapped: input_scale*x + input_offset)"),
            vec("xd", 2, "input", "continuous", "desired state at the current communication point"),
            vec("xd_dot", 3, "input", "continuous", "derivative of the desired state"),
            vec("u", 4, "output", "continuous",
                "control input -phi_hat - k_e e - k_s sgn(e) + xd_dot, clipped to [u_min, u_max]", ()),
            vec("phi_hat", 5, "output", "continuous", "the network's estimate of the drift f(x)", ()),
            Variable("theta_norm", 6, "output", "discrete", "norm of the parameter vector theta"),
            tun("k_e", 7, "feedback gain", g.k_e),
            tun("k_s", 8, "sliding gain", g.k_s),
            tun("gamma", 9, "adaptation gain (Gamma = gamma I)", g.gamma),
            tun("theta_bar", 10, "radius of the projection ball", g.theta_bar),
            tun("adapt", 11, "true: theta adapts at every doStep; false: theta frozen", True, boolean=True),
            vec("u_min", 12, "parameter", "tunable", "lower actuator limit", (-inf,)),
            vec("u_max", 13, "parameter", "tunable", "upper actuator limit", (inf,)),
            vec("input_scale", 14, "parameter", "tunable", "measured state x = input_scale*x_in + input_offset",
                (1.0,)),
            vec("input_offset", 15, "parameter", "tunable", "see input_scale", (0.0,)),
            Variable("theta0", 16, "parameter", "fixed", "initial parameter vector theta(0)",
                     self.network.num_params, tuple(float(v) for v in self.theta0)),
            Variable("theta", 17, "local", "discrete", "current parameter vector theta (adapted by doStep)",
                     self.network.num_params),
        ]
        return out

    def scalars(self) -> list[tuple[Variable, int, str, int]]:
        """FMI 2.0 view: ``(variable, element, name, vr)`` per scalar, element 0-based."""
        rows = []
        for v in self.variables():
            if v.size == 1:
                rows.append((v, 0, v.name, VR_BASE * v.group))
            else:
                rows += [(v, i, f"{v.name}[{i + 1}]", VR_BASE * v.group + i + 1) for i in range(v.size)]
        return rows

    def token(self) -> str:
        """A GUID that changes with the interface, the network, ``θ̂(0)`` and the defaults."""
        digest = hashlib.sha256(repr((self.fmi_version, self.name, self.network, self.gains, self.step,
                                      self.variables())).encode())
        digest.update(self.theta0.tobytes())
        return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"lbkan-fmu/export/{digest.hexdigest()}")) + "}"
