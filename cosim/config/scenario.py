"""Scenario files: frozen dataclasses loaded from TOML with strict validation.

A scenario is everything a run needs except the seed's draws.  The defaults of every dataclass
here *are* the paper scenario (docs/method.md §6), so ``Scenario()`` is the embedded default the
CLI runs with no file; ``scenarios/paper.toml`` spells the same values out (a test checks they agree).

Validation happens once, here, at the boundary: an unknown key, a wrong type or an out-of-range
value raises :class:`ConfigError` with one line naming the file, the table and key, and what was
expected.  Everything downstream trusts the dataclasses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from cosim.config.plant import MAX_SUBSTEPS, PlantConfig  # noqa: F401  (re-exported)
from cosim.config.schema import FieldError, build, need, need_span
from cosim.config.toml_file import TOO_DEEP, read_toml
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError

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
class RunConfig:
    """``[run]``: timing, seed and recording.

    ``duration`` T (s); ``step`` h, the communication and control step (s);
    ``t0`` start time; ``seed`` the run's seed (overridden by ``--seed``);
    ``steady_from`` start of the window of the steady-state metrics (s);
    ``record_every`` keep every N-th sample in the time series (metrics use
    every sample); ``snapshot_every`` interval of the θ̂ snapshots (s; the
    first and the last step are always kept); ``state_limit``: the run ends
    *failed* when a state component's magnitude exceeds it (divergence).
    """

    duration: float = 100.0
    step: float = 0.001
    t0: float = 0.0
    seed: int = 0
    steady_from: float = 10.0
    record_every: int = 10
    snapshot_every: float = 10.0
    state_limit: float = 1e9

    def __post_init__(self):
        need(self.step > 0 and math.isfinite(self.step), "step", f"expected a number > 0, got {self.step}")
        need(self.duration > 0 and math.isfinite(self.duration), "duration",
              f"expected a number > 0, got {self.duration}")
        need(self.duration >= self.step, "duration", f"must be at least one step ({self.step}), got {self.duration}")
        # Time is t0 + k h: far from 0 a double resolves t no finer than its ulp;
        # keep that below a thousandth of the step (|t| up to ~1e13 h).
        key = "t0" if abs(self.t0) >= self.duration else "duration"
        need(math.ulp(abs(self.t0) + self.duration) <= 1e-3 * self.step, key,
             f"too large for the step {self.step}: t0 + k*h would not resolve a thousandth of h "
             f"(|t0| + duration = {abs(self.t0) + self.duration:g} s), got {getattr(self, key)}")
        need(self.seed >= 0, "seed", f"expected an integer >= 0, got {self.seed}")
        need(self.steady_from >= 0, "steady_from", f"expected a number >= 0, got {self.steady_from}")
        need(self.record_every >= 1, "record_every", f"expected an integer >= 1, got {self.record_every}")
        need(self.state_limit > 0, "state_limit", f"expected a number > 0, got {self.state_limit}")
        need(self.snapshot_every >= self.step, "snapshot_every",
             f"expected a number >= the step ({self.step}), got {self.snapshot_every}")

    @property
    def n_steps(self) -> int:
        """Number of steps, ``round(T / h)`` (T need not be an exact multiple)."""
        return max(1, round(self.duration / self.step))


@dataclass(frozen=True)
class ReferenceConfig:
    """``[reference]``: ``xd(t) = offset + a sin(b t + c)``.

    ``kind``: ``"sinusoid"`` (the one kind); ``offset`` added to every component.
    ``a ~ U(amplitude)``, ``b ~ U(frequency)`` (rad/s), ``c ~ U(phase)`` (rad),
    each a ``[low, high]`` pair.  ``per_component = false`` draws one
    ``(a, b, c)`` for all components (the paper), ``true`` one per component.
    """

    kind: str = "sinusoid"
    amplitude: tuple[float, float] = (0.5, 1.5)
    frequency: tuple[float, float] = (0.2, 0.5)
    phase: tuple[float, float] = (0.0, math.pi)
    per_component: bool = False
    offset: float = 0.0

    def __post_init__(self):
        need(self.kind == "sinusoid", "kind", f"expected \"sinusoid\", got {self.kind!r}")
        for key in ("amplitude", "frequency", "phase"):
            need_span(*getattr(self, key), key, strict=False)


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
    u_const: tuple[float, ...] = ()
    fmu: str = ""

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


def _with_widths(ctrl=None) -> list[str]:     # the kinds whose table has ``widths``: the ends are the plant's n
    return [k for k in registry.tables() if hasattr(getattr(ctrl or ControllerConfig(), k, None), "widths")]


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file; ``source`` is where it was read from (not a TOML key)."""

    run: RunConfig = field(default_factory=RunConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    source: str = field(default="<paper default>", compare=False, metadata={"toml": False})

    def __post_init__(self):
        n = self.plant.n
        x0 = self.plant.x0
        need(isinstance(x0, str) or len(x0) in (0, n), "plant.x0", f"expected {n} values or none, got {len(x0)}")
        if registry.has_role(self.controller.kind, registry.CONSTANT):   # observe-only: no network, no model
            return
        try:
            self.plant.check_actuated()
        except FieldError as exc:
            raise FieldError(f"plant.{exc.key}", str(exc)) from None
        for name in _with_widths(self.controller):
            w = getattr(self.controller, name).widths
            need(w[0] == n and w[-1] == n, f"controller.{name}.widths",
                  f"first and last width must equal the plant's state dimension {n}, got {list(w)}")
        lqr = self.controller.lqr
        for key in ("q", "r", "x_op"):
            v = getattr(lqr, key)
            need(len(v) in ((0, n) if key == "x_op" else (1, n)), f"controller.lqr.{key}",
                  f"expected {'1 or ' if key != 'x_op' else 'none or '}{n} values, got {len(v)}")
        if lqr.a:
            need(len(lqr.a) == n and all(len(row) == n for row in lqr.a), "controller.lqr.a",
                  f"expected an {n}x{n} matrix")
            need(len(lqr.b) == n and all(len(row) == n for row in lqr.b), "controller.lqr.b",
                  f"expected an {n}x{n} matrix")

    def replace(self, **sections) -> "Scenario":
        """A copy with whole sections, or ``section__key`` values, replaced.

        The result goes through the same checks as a file (types, ranges,
        one-line :class:`ConfigError` naming ``source`` and the key), so a
        command-line override cannot slip past them.
        """
        data = to_dict(self)
        for name, value in sections.items():
            sec, _, key = name.partition("__")
            if key:
                data[sec] = {**data[sec], key: _plain(value)}
            else:
                data[sec] = _plain(value)
        return from_dict(data, source=self.source)


def _follow_plant(data: dict, base: Path | None, fmu_base: Path | None = None) -> dict:
    """Fill in what follows from the file and the plant: relative paths, network end widths.

    A network whose widths the file does not give takes the default hidden
    widths between the plant's dimension n at both ends (``[n, 6, 4, n]`` for
    the KAN), so a scenario for a 3-state FMU needs no widths; widths that are
    given are checked against n as they are.
    """
    ctrl = data.get("controller")
    if isinstance(ctrl, dict) and base is not None:
        ctrl = data["controller"] = dict(ctrl)
        for name in registry.networks():
            table = ctrl.get(name)
            if isinstance(table, dict) and isinstance(table.get("init"), str) and table["init"]:
                if not Path(table["init"]).is_absolute():
                    ctrl[name] = {**table, "init": str((base / table["init"]).resolve())}
        if isinstance(ctrl.get("fmu"), str) and ctrl["fmu"] and not Path(ctrl["fmu"]).is_absolute():
            ctrl["fmu"] = str((base / ctrl["fmu"]).resolve())
    plant = data.get("plant")
    if not isinstance(plant, dict) or plant.get("kind") != "fmu":
        return data
    data = {**data, "plant": dict(plant)}
    fmu = data["plant"].get("fmu")
    fmu_base = fmu_base or base     # an FMU folder given on the command line, else the scenario's folder
    if isinstance(fmu, str) and fmu and fmu_base is not None and not Path(fmu).is_absolute():
        data["plant"]["fmu"] = str((Path(fmu_base) / fmu).resolve())
    _expand_arrays(data["plant"])
    states = data["plant"].get("states")
    n = len(states) if isinstance(states, list) and states else None
    ctrl = data.get("controller", {})
    if n is None or not isinstance(ctrl, dict):
        return data
    ctrl = data["controller"] = dict(ctrl)
    for name in _with_widths():
        table, cfg = ctrl.get(name, {}), getattr(ControllerConfig(), name)
        if isinstance(table, dict) and "widths" not in table:
            ctrl[name] = {**table, "widths": [n, *cfg.widths[1:-1], n]}
    return data


def _expand_arrays(plant: dict) -> None:
    """Array names in ``inputs`` / ``states`` / ``drift`` written out as elements (n counts elements)."""
    fmu = plant.get("fmu")
    if not (isinstance(fmu, str) and Path(fmu).is_file()):
        return
    from plants.fmu.variables import element_names

    starts = plant.get("start_values") if isinstance(plant.get("start_values"), dict) else {}
    for key in ("inputs", "states", "drift"):
        names = plant.get(key)
        if isinstance(names, list) and names and all(isinstance(n, str) for n in names):
            plant[key] = element_names(fmu, names, starts) or names


def from_dict(data: dict, source: str = "<dict>", base: Path | None = None, fmu_dir=None) -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML table.

    ``base``: the folder relative paths are resolved against; ``fmu_dir``,
    when given, the one a relative ``[plant] fmu`` is resolved against.
    """
    try:
        scenario = build(Scenario, _follow_plant(data, base, fmu_dir), "")
    except FieldError as exc:
        raise ConfigError(f"{source}: {exc.key}: {exc}") from None
    except RecursionError:          # values nested hundreds deep (the checks walk them recursively)
        raise ConfigError(f"{source}: {TOO_DEEP}") from None
    return dataclasses.replace(scenario, source=source)


def load(path, fmu_dir=None) -> Scenario:
    """Read a scenario file; every problem is a one-line :class:`ConfigError`.

    ``fmu_dir``: the folder a relative ``[plant] fmu`` names a file in (default: the file's folder).
    """
    path = Path(path)
    data = read_toml(path)
    if fmu_dir is not None and not Path(fmu_dir).is_dir():
        raise ConfigError(f"{fmu_dir}: no such FMU folder (given by --fmu-dir or LBKAN_FMU_DIR)")
    return from_dict(data, source=str(path), base=path.parent, fmu_dir=fmu_dir)


def _plain(obj):
    """Dataclasses as tables and tuples as lists: the form TOML parsing gives."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.metadata.get("toml", True)}
    if isinstance(obj, (tuple, list)):
        return [_plain(v) for v in obj]
    return obj


def to_dict(scenario: Scenario) -> dict:
    """The scenario as a TOML-ready table (``source`` left out)."""
    return _plain(scenario)


def dumps(scenario: Scenario) -> str:
    """The resolved scenario as TOML text; ``load`` of it gives an equal scenario."""
    import tomli_w

    return tomli_w.dumps(to_dict(scenario))
