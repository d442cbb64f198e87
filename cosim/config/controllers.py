"""``[controller]`` and its tables: which controller a run uses, the shared law gains, each kind's table.

One dataclass per ``[controller.<name>]`` table of :mod:`lbkan_fmu.registry`; :class:`ControllerConfig`
holds them as fields of the same names.  Split out of :mod:`cosim.config.scenario`, which re-exports
every name here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cosim.config.rivals import GainScheduledConfig, LQIConfig, PIDConfig, PlaceConfig
from cosim.config.adaptive import HinfConfig, MRACConfig
from cosim.config.mechanical import ComputedTorqueConfig, PDFFConfig
from cosim.config.schema import need, need_span
from lbkan_fmu import registry

#: Size limits, far above any real use, that keep a typo from asking for
#: terabytes or hours before the first step (substeps: :mod:`cosim.config.plant`):
#: network widths and depth, spline grid intervals and order, parameters.
MAX_WIDTH = 4096
MAX_LAYERS = 64
MAX_GRID = 10_000
MAX_PARAMS = 10_000_000


def need_widths(widths, key: str = "widths") -> None:
    need(2 <= len(widths) <= MAX_LAYERS and min(widths) >= 1 and max(widths) <= MAX_WIDTH, key,
         f"expected 2 to {MAX_LAYERS} integers in [1, {MAX_WIDTH}], got {list(widths)}")



@dataclass(frozen=True)
class KANConfig:
    """``[controller.lbkan]``: the KAN and its adaptation gain ``Γ = gamma·I``.

    ``widths`` first and last must equal the plant's state dimension.
    ``grid_size`` G intervals and ``spline_order`` k of every edge's B-splines.
    ``grid_ranges``: one ``[low, high]`` per layer (default ±8 first, ±2 hidden).
    ``init``: a file written by ``lbkan-fmu init-search`` whose ``θ̂(0)`` every
    run starts from (relative to the scenario file; empty: draw ``θ̂(0)``).
    The baselines' tables take ``init`` too.
    """

    widths: tuple[int, ...] = (4, 6, 4, 4)
    grid_size: int = 5
    spline_order: int = 3
    grid_ranges: tuple[tuple[float, float], ...] = ((-8.0, 8.0), (-2.0, 2.0), (-2.0, 2.0))
    gamma: float = 4.2
    init: str = ""

    def __post_init__(self):
        need_widths(self.widths)
        need(1 <= self.grid_size <= MAX_GRID, "grid_size", f"expected an integer in [1, {MAX_GRID}], got {self.grid_size}")
        need(0 <= self.spline_order <= 10, "spline_order", f"expected an integer in [0, 10], got {self.spline_order}")
        need(len(self.grid_ranges) == len(self.widths) - 1, "grid_ranges",
              f"expected one [low, high] per layer ({len(self.widths) - 1}), got {len(self.grid_ranges)}")
        for lo, hi in self.grid_ranges:
            need_span(lo, hi, "grid_ranges")
        edges = sum(a * b for a, b in zip(self.widths, self.widths[1:]))
        need(edges * (self.grid_size + self.spline_order + 1) <= MAX_PARAMS, "grid_size",
             f"widths {list(self.widths)} with grid_size {self.grid_size} give more than {MAX_PARAMS} parameters")
        need(self.gamma > 0, "gamma", f"expected a number > 0, got {self.gamma}")


@dataclass(frozen=True)
class DNNConfig:
    """``[controller.lbdnn]``: the Lb-DNN baseline (Patil et al. 2022), ``tanh``, bias-augmented.

    ``widths`` of the layers (first and last: the plant's state dimension);
    ``gamma`` the adaptation gain ``Γ = gamma·I``; ``init`` as for the KAN.
    """

    widths: tuple[int, ...] = (4, 5, 5, 5, 4)
    gamma: float = 6.0
    init: str = ""

    def __post_init__(self):
        need_widths(self.widths)
        need(self.gamma > 0, "gamma", f"expected a number > 0, got {self.gamma}")


@dataclass(frozen=True)
class LSTMConfig:
    """``[controller.lblstm]``: the Lb-LSTM baseline (Griffis et al. 2023), one cell.

    ``units`` the cell's hidden units (ĥ, ĉ carried between steps); ``gamma``
    the adaptation gain ``Γ = gamma·I``; ``init`` as for the KAN.
    """

    units: int = 5
    gamma: float = 20.0
    init: str = ""

    def __post_init__(self):
        need(1 <= self.units <= MAX_WIDTH, "units", f"expected an integer in [1, {MAX_WIDTH}], got {self.units}")
        need(self.gamma > 0, "gamma", f"expected a number > 0, got {self.gamma}")


@dataclass(frozen=True)
class LQRConfig:
    """``[controller.lqr]``: a linear-quadratic regulator designed with python-control.

    ``q``, ``r``: one value (times the identity) or ``n`` values (a diagonal).
    ``design``: ``"continuous"`` (``control.lqr`` on the linearisation) or
    ``"discrete"`` (``control.dlqr`` at the communication step).
    ``feedforward``: ``"xd_dot"`` (``u = ẋd − K e``) or ``"model"`` (also
    cancels the linearised drift at ``xd``).  ``x_op``: the operating point
    (empty: the origin, ``u = 0``).  ``a``, ``b``: a model given directly
    (for an FMU plant that cannot be linearised by finite differences).
    """

    q: tuple[float, ...] = (1.0,)
    r: tuple[float, ...] = (0.01,)
    design: str = "continuous"
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()
    a: tuple[tuple[float, ...], ...] = ()
    b: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self):
        need(len(self.q) >= 1 and min(self.q) >= 0, "q", f"expected values >= 0, got {list(self.q)}")
        need(len(self.r) >= 1 and min(self.r) > 0, "r", f"expected values > 0, got {list(self.r)}")
        need(self.design in ("continuous", "discrete"), "design",
              f"expected \"continuous\" or \"discrete\", got {self.design!r}")
        need(self.feedforward in ("xd_dot", "model"), "feedforward",
              f"expected \"xd_dot\" or \"model\", got {self.feedforward!r}")
        need(bool(self.a) == bool(self.b), "a", "give both a and b, or neither")


@dataclass(frozen=True)
class ControllerConfig:
    """``[controller]``: which controller ``run`` uses and the shared law gains.

    ``kind``: a kind of :mod:`lbkan_fmu.registry` (its table: the field of its name).  ``k_e``,
    ``k_s``: feedback and sliding gains (shared by the Lyapunov-based controllers, as in the
    paper's comparison); ``theta_bar``: projection radius; ``init_low``, ``init_high``:
    ``θ̂(0) ~ U(init_low, init_high)``.  ``kind = "none"`` runs observe-only: the plant's inputs
    held at zero, or at ``u_const`` (one value per input, or one for all).  ``kind = "fmu"`` runs
    an exported controller FMU (``lbkan-fmu fmu export``), the file ``fmu`` (relative to the
    scenario file).

    Second-order plants (``[plant] order = 2``, docs/method.md): the Lyapunov-based kinds run the
    filtered-error law with ``r = ė + α e``, ``alpha`` α (> 0; one value, or one per position) and
    ``k_e`` acting as ``k_r``; ``network_input`` is ``"state"`` (``ζ = [q; q̇]``, the network's first
    width 2n) or ``"state+reference"`` (``ζ = [q; q̇; qd; q̇d; q̈d]``, first width 5n), the last width
    n.  ``adapt = false`` holds ``θ̂`` at ``θ̂(0)`` (both orders: what the network adds).
    """

    kind: str = "lbkan"
    k_e: float = 11.0
    k_s: float = 0.01
    theta_bar: float = 5.0
    init_low: float = -0.1
    init_high: float = 0.1
    lbkan: KANConfig = field(default_factory=KANConfig)
    lbdnn: DNNConfig = field(default_factory=DNNConfig)
    lblstm: LSTMConfig = field(default_factory=LSTMConfig)
    lqr: LQRConfig = field(default_factory=LQRConfig)
    lqi: LQIConfig = field(default_factory=LQIConfig)
    pid: PIDConfig = field(default_factory=PIDConfig)
    place: PlaceConfig = field(default_factory=PlaceConfig)
    gain_scheduled: GainScheduledConfig = field(default_factory=GainScheduledConfig)
    hinf: HinfConfig = field(default_factory=HinfConfig)
    mrac: MRACConfig = field(default_factory=MRACConfig)
    computed_torque: ComputedTorqueConfig = field(default_factory=ComputedTorqueConfig)
    pd_ff: PDFFConfig = field(default_factory=PDFFConfig)
    u_const: tuple[float, ...] = ()
    fmu: str = ""
    alpha: float | tuple[float, ...] = 2.0
    network_input: str = "state"
    adapt: bool = True

    def __post_init__(self):
        need(registry.get(self.kind) is not None, "kind",
              f"expected one of {', '.join(registry.names())}, got {self.kind!r}")
        if registry.has_role(self.kind, registry.FMU):
            need(bool(self.fmu) and Path(self.fmu).is_file(), "fmu",
                 f"expected an existing controller FMU file for kind = \"{self.kind}\", got {self.fmu!r}")
        need(self.k_e > 0, "k_e", f"expected a number > 0, got {self.k_e}")
        need(self.k_s >= 0, "k_s", f"expected a number >= 0, got {self.k_s}")
        need(self.theta_bar > 0, "theta_bar", f"expected a number > 0, got {self.theta_bar}")
        need(self.init_low <= self.init_high, "init_low", f"must not exceed init_high ({self.init_high})")
        need_span(self.init_low, self.init_high, "init_low", strict=False)
        alpha = self.alpha_values(None)
        need(len(alpha) >= 1 and all(a > 0 for a in alpha), "alpha",
             f"expected a number > 0 or one per position, all > 0, got {self.alpha}")
        need(self.network_input in NETWORK_INPUTS, "network_input",
             f"expected one of {', '.join(repr(k) for k in NETWORK_INPUTS)}, got {self.network_input!r}")

    def alpha_values(self, n: int | None) -> tuple[float, ...]:
        """``alpha`` as a tuple; as n values when ``n`` is given (a FieldError unless 1 or n were given)."""
        alpha = (float(self.alpha),) if isinstance(self.alpha, (int, float)) else tuple(self.alpha)
        if n is None:
            return alpha
        need(len(alpha) in (1, n), "alpha", f"expected 1 or {n} values (one per position), got {len(alpha)}")
        return alpha * n if len(alpha) == 1 else alpha

    def zeta_width(self, n: int, order: int) -> int:
        """The network input's length: n (order 1), 2n (ζ = [q; q̇]) or 5n (ζ with the reference)."""
        return n if order == 1 else NETWORK_INPUTS[self.network_input] * n


#: ``[controller] network_input`` and the length of ζ in multiples of n (order 2).
NETWORK_INPUTS = {"state": 2, "state+reference": 5}


def kinds_with_widths(ctrl=None) -> list[str]:
    """The kinds whose table has ``widths`` (whose first and last width are the plant's n)."""
    return [k for k in registry.tables() if hasattr(getattr(ctrl or ControllerConfig(), k, None), "widths")]
