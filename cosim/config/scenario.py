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

from cosim.config.controllers import (MAX_GRID, MAX_LAYERS, MAX_PARAMS, MAX_WIDTH, NETWORK_INPUTS, ControllerConfig,  # noqa: F401
                                      DNNConfig, KANConfig, LQRConfig, LSTMConfig, kinds_with_widths, need_widths)
from cosim.config.disturbance import DisturbanceConfig, check_aliases as check_disturbance_aliases, resolve as resolve_disturbance
from cosim.config.disturbance import channels as disturbance_channels
from cosim.config.plant import MAX_SUBSTEPS, PlantConfig  # noqa: F401  (re-exported)
from cosim.config.reference import ReferenceConfig  # noqa: F401  (re-exported)
from cosim.config.mechanical import check_mechanical
from cosim.config.schema import FieldError, build, need
from cosim.config.toml_file import TOO_DEEP, read_toml
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError

@dataclass(frozen=True)
class RunConfig:
    """``[run]``: timing, seed and recording.

    ``duration`` T (s); ``step`` h, the communication and control step (s);
    ``t0`` start time; ``seed`` the run's seed (overridden by ``--seed``);
    ``steady_from`` start of the window of the steady-state metrics (s);
    ``record_every`` keep every N-th sample in the time series (metrics use
    every sample); ``snapshot_every`` interval of the θ̂ snapshots (s; the
    first and the last step are always kept); ``state_limit``: the run ends
    *failed* when a state component's magnitude exceeds it (divergence);
    ``measurement_noise``: the standard deviation σ (one value, or one per
    state) of the white Gaussian noise on what the controller sees, ``x_k +
    σ w_k`` (the recorded ``x`` and ``e`` stay the true ones; docs/guide/signals.md).
    """

    duration: float = 100.0
    step: float = 0.001
    t0: float = 0.0
    seed: int = 0
    steady_from: float = 10.0
    record_every: int = 10
    snapshot_every: float = 10.0
    state_limit: float = 1e9
    measurement_noise: float | tuple[float, ...] = 0.0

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
        sigma = (self.measurement_noise,) if isinstance(self.measurement_noise, float) else self.measurement_noise
        need(len(sigma) >= 1 and all(s >= 0 for s in sigma), "measurement_noise",
             f"expected a number >= 0 or one per state, got {self.measurement_noise}")
        need(self.snapshot_every >= self.step, "snapshot_every",
             f"expected a number >= the step ({self.step}), got {self.snapshot_every}")

    def noise_sigma(self, n: int) -> tuple[float, ...]:
        """``measurement_noise`` as n values (a FieldError naming the key when they are not 1 or n)."""
        sigma = (self.measurement_noise,) if isinstance(self.measurement_noise, float) else self.measurement_noise
        need(len(sigma) in (1, n), "measurement_noise", f"expected 1 or {n} values (one per state), got {len(sigma)}")
        return tuple(sigma) * n if len(sigma) == 1 else tuple(sigma)

    @property
    def n_steps(self) -> int:
        """Number of steps, ``round(T / h)`` (T need not be an exact multiple)."""
        return max(1, round(self.duration / self.step))



@dataclass(frozen=True)
class Scenario:
    """A whole scenario file; ``source`` is where it was read from (not a TOML key)."""

    run: RunConfig = field(default_factory=RunConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    source: str = field(default="<paper default>", compare=False, metadata={"toml": False})

    def __post_init__(self):
        n = self.plant.n
        x0 = self.plant.x0
        need(isinstance(x0, str) or len(x0) in (0, n), "plant.x0", f"expected {n} values or none, got {len(x0)}")
        order, n_q = self.plant.order, self.plant.n_q
        try:        # the reference tracks the positions of an order-2 plant
            self.reference.check(n_q, self.plant.measured[:n_q] if self.plant.kind in ("fmu", "ssp") else
                                 tuple(f"x{i + 1}" for i in range(n_q)))
            if order == 2:
                self.reference.check_smooth(n_q, self.plant.measured[:n_q] if self.plant.kind in ("fmu", "ssp") else
                                            tuple(f"x{i + 1}" for i in range(n_q)))
        except FieldError as exc:
            raise FieldError(f"reference.{exc.key}", str(exc)) from None
        try:
            self.disturbance.check(*disturbance_channels(self.plant))
        except FieldError as exc:
            raise FieldError(f"disturbance.{exc.key}", str(exc)) from None
        check_disturbance_aliases(self.disturbance, self.plant)
        try:
            self.run.noise_sigma(n)
        except FieldError as exc:
            raise FieldError(f"run.{exc.key}", str(exc)) from None
        if registry.has_role(self.controller.kind, registry.CONSTANT):   # observe-only: no network, no model
            return
        try:
            self.plant.check_actuated()
        except FieldError as exc:
            raise FieldError(f"plant.{exc.key}", str(exc)) from None
        try:
            self.controller.alpha_values(n_q)
        except FieldError as exc:
            raise FieldError(f"controller.{exc.key}", str(exc)) from None
        width = self.controller.zeta_width(n_q, order)
        for name in kinds_with_widths(self.controller):
            w = getattr(self.controller, name).widths
            if order == 2:
                need(w[0] == width and w[-1] == n_q, f"controller.{name}.widths",
                     f"expected the first width len(ζ) = {width} (network_input = "
                     f"{self.controller.network_input!r}) and the last n = {n_q} for order = 2, got {list(w)}")
            need(w[0] == n and w[-1] == n or order == 2, f"controller.{name}.widths",
                  f"first and last width must equal the plant's state dimension {n}, got {list(w)}")
        check_mechanical(self)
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

    def applied_disturbance(self, warn: bool = False) -> DisturbanceConfig:
        """The ``[disturbance]`` the run applies (kind filled in for the plant, the old ``[plant] d_amp``)."""
        return resolve_disturbance(self.disturbance, self.plant, self.source, warn)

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
    ref = data.get("reference")
    if isinstance(ref, dict) and isinstance(ref.get("file"), str) and ref["file"] and base is not None:
        if not Path(ref["file"]).is_absolute():     # a reference CSV, relative to the scenario file
            data = {**data, "reference": {**ref, "file": str((base / ref["file"]).resolve())}}
    plant = data.get("plant")
    if not isinstance(plant, dict) or plant.get("kind") not in ("fmu", "linear", "arm", "ssp"):
        return data
    data = {**data, "plant": dict(plant)}
    for key in ("ssp", "ssd"):      # an SSP system, relative to the scenario file (or the FMU folder)
        given = plant.get(key)
        if isinstance(given, str) and given and (fmu_base or base) is not None and not Path(given).is_absolute():
            data["plant"][key] = str((Path(fmu_base or base) / given).resolve())
    order = plant.get("order", 1)
    if plant.get("kind") == "arm":      # second order by nature: [q1, q2, q̇1, q̇2]
        need("order" not in plant or order == 2, "plant.order",
             f"the arm is second order (order = 2, or leave it out), got order = {order}")
        order, states = 2, [None] * 4
    elif plant.get("kind") == "linear":     # n is the size of the matrix a
        states = plant.get("a")
    elif plant.get("kind") == "ssp":
        states = plant.get("states")
    else:
        fmu = data["plant"].get("fmu")
        fmu_base = fmu_base or base     # an FMU folder given on the command line, else the scenario's folder
        if isinstance(fmu, str) and fmu and fmu_base is not None and not Path(fmu).is_absolute():
            data["plant"]["fmu"] = str((Path(fmu_base) / fmu).resolve())
        _expand_arrays(data["plant"])
        states = data["plant"].get("states") or data["plant"].get("positions")
        if order == 2 and isinstance(states, list):
            states = states * 2     # n counts q and q̇
    n = len(states) if isinstance(states, list) and states else None
    ctrl = data.get("controller", {})
    if n is None or not isinstance(ctrl, dict):
        return data
    ctrl = data["controller"] = dict(ctrl)
    n_in = n_out = n
    if order == 2 and n % 2 == 0:   # ζ in, the n_q positions' estimate out (a bad order: the plant's error)
        n_out = n // 2
        n_in = NETWORK_INPUTS.get(ctrl.get("network_input", "state"), 2) * n_out
    for name in kinds_with_widths():
        table, cfg = ctrl.get(name, {}), getattr(ControllerConfig(), name)
        if isinstance(table, dict) and "widths" not in table:
            ctrl[name] = {**table, "widths": [n_in, *cfg.widths[1:-1], n_out]}
    return data


def _expand_arrays(plant: dict) -> None:
    """Array names in ``inputs`` / ``states`` / ``drift`` written out as elements (n counts elements)."""
    fmu = plant.get("fmu")
    if not (isinstance(fmu, str) and Path(fmu).is_file()):
        return
    from plants.fmu.variables import element_names

    starts = plant.get("start_values") if isinstance(plant.get("start_values"), dict) else {}
    for key in ("inputs", "states", "drift", "positions", "velocities"):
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
