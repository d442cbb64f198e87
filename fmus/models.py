"""The table of the project's FMUs: the single source of truth for their variables.

From one :class:`ModelSpec`, :mod:`fmus.write_description` generates both the
``modelDescription.xml`` and the C header ``model_config.h`` compiled into the
binary, so value references, start values and sizes cannot disagree.

Value references follow one scheme in every FMU (``i`` = 1..n, ``k`` = 1..)::

    0        time (FMI 3.0 only)
    i        states x_i / w_i
    10 + i   der(x_i)
    20 + i   inputs u_i
    30 + i   outputs f_i (the true drift)
    40 + k   Real/Float64 parameters: d_amp, d_freq, then model-specific
    50 + k   Integer/Int32 parameters: integrator, n_substeps, then model-specific
"""

from __future__ import annotations

from dataclasses import dataclass

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


@dataclass(frozen=True)
class Param:
    name: str
    start: float
    description: str
    unit: str | None = None
    integer: bool = False
    min: int = INT32_MIN      # integer parameters only (checked by the C code)
    max: int = INT32_MAX


@dataclass(frozen=True)
class Var:
    """One model variable, as both the XML and the C table need it."""

    name: str
    vr: int
    kind: str                 # C VarKind suffix: TIME STATE DERIVATIVE INPUT OUTPUT REAL_PARAM INT_PARAM
    index: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    description: str
    unit: str | None = None
    integer: bool = False
    min: int = INT32_MIN
    max: int = INT32_MAX
    derivative_of: int | None = None   # vr of the state whose derivative this is


@dataclass(frozen=True)
class ModelSpec:
    name: str                           # modelIdentifier, also the .fmu file stem
    fmi_version: str                    # "2.0" or "3.0"
    model_dir: str                      # folder of fmus/src holding model.c
    description: str
    states: tuple[str, ...]
    drift_deps: tuple[tuple[int, ...], ...]   # 0-based states each f_i depends on
    params: tuple[Param, ...] = ()      # model-specific, after the common ones
    state_unit: str | None = None
    rate_unit: str | None = None        # unit of u, f and der(x)
    co_simulation: bool = True
    model_exchange: bool = True
    headers: tuple[str, ...] = ()       # extra files under src/ the model includes
    gain: bool = False                  # an algebraic gain: outputs tau_i = K u_i, no states exposed

    @property
    def n(self) -> int:
        return len(self.states)

    def real_params(self) -> tuple[Param, ...]:
        common = (
            Param("d_amp", 0.1, "disturbance amplitude: d_i(t) = d_amp*cos(d_freq*t) on every state",
                  self.rate_unit),
            Param("d_freq", 0.5, "disturbance angular frequency", "rad/s"),
        )
        return common + tuple(p for p in self.params if not p.integer)

    def int_params(self) -> tuple[Param, ...]:
        common = (
            Param("integrator", 1, "co-simulation integrator: 0 forward Euler, 1 classical RK4",
                  integer=True, min=0, max=1),
            Param("n_substeps", 1, "co-simulation integrator substeps per communication step",
                  integer=True, min=1),
        )
        return common + tuple(p for p in self.params if p.integer)

    def variables(self) -> list[Var]:
        """All variables, in modelDescription order (FMI 2.0 indices are 1-based positions)."""
        v: list[Var] = []
        if self.fmi_version.startswith("3"):
            v.append(Var("time", 0, "TIME", 0, "independent", "continuous", None, None,
                         "simulation time", "s"))
        for i, s in enumerate(() if self.gain else self.states):
            v.append(Var(s, 1 + i, "STATE", i, "output", "continuous", "exact", 0.0,
                         f"state {s}; its start value is the initial state", self.state_unit))
        for i, s in enumerate(() if self.gain else self.states):
            v.append(Var(f"der({s})", 11 + i, "DERIVATIVE", i, "local", "continuous", "calculated", None,
                         f"F_{i + 1}(t, x) = f_{i + 1} + u{i + 1} + d(t)", self.rate_unit, derivative_of=1 + i))
        for i in range(self.n):
            v.append(Var(f"u{i + 1}", 21 + i, "INPUT", i, "input", "continuous", None, 0.0,
                         f"command u{i + 1} of the gain" if self.gain else
                         f"input on der({self.states[i]}), held over a communication step", self.rate_unit))
        for i in range(self.n):
            if self.gain:
                v.append(Var(f"tau{i + 1}", 31 + i, "OUTPUT", i, "output", "continuous", "calculated", None,
                             f"tau{i + 1} = K*u{i + 1} (direct feed-through)", self.rate_unit))
                continue
            v.append(Var(f"f{i + 1}", 31 + i, "OUTPUT", i, "output", "continuous", "calculated", None,
                         f"true drift f_{i + 1}(x) at the current state", self.rate_unit))
        for k, p in enumerate(self.real_params()):
            v.append(Var(p.name, 41 + k, "REAL_PARAM", k, "parameter", "fixed", "exact", float(p.start),
                         p.description, p.unit))
        for k, p in enumerate(self.int_params()):
            v.append(Var(p.name, 51 + k, "INT_PARAM", k, "parameter", "fixed", "exact", int(p.start),
                         p.description, None, True, p.min, p.max))
        return v

    def sources(self) -> tuple[str, ...]:
        """Files under fmus/src compiled into (and shipped with) this FMU."""
        wrapper = ("common/fmi2_wrapper.c",) if self.fmi_version == "2.0" else (
            "common/fmi3_wrapper.c", "common/fmi3_stubs.c")
        return (*COMMON_SOURCES, "common/model.h", "common/model_core.c", *wrapper, *self.headers,
                f"{self.model_dir}/model.c")


#: The component-independent part of the C code (fmu_core.h), compiled into every FMU built here.
COMMON_SOURCES = ("common/fmu_types.h", "common/fmu_core.h", "common/fmu_core.c")

_X = ("x1", "x2", "x3", "x4")
_PAPER_DEPS = ((0, 1), (1, 2), (0, 1, 2, 3), (0, 1, 3))
#: Time events that change nothing: a model-exchange master must still stop its solver at them.
_EVENT_PARAMS = (
    Param("event_period", 0.0, "time events at every multiple of event_period (0: none); nothing changes at "
          "them, but a model-exchange master must end its solver steps there", "s"),
)
_PAPER = "the paper plant xdot = f(x) + u + d(t), n = 4"

_RIGID_PARAMS = (
    Param("J1", 0.12, "principal moment of inertia about body axis 1", "kg.m2"),
    Param("J2", 0.09, "principal moment of inertia about body axis 2", "kg.m2"),
    Param("J3", 0.17, "principal moment of inertia about body axis 3", "kg.m2"),
    Param("c", 0.05, "quadratic aerodynamic damping: -c*w_i*|w_i|", "1/rad"),
)
_RIGID = "rigid-body angular rates: wdot = -J^-1 (w x J w) - c w|w| + u + d(t), n = 3"
_ALL3 = ((0, 1, 2),) * 3

_FAULT_PARAMS = (
    Param("fault_time", 1.0, "the fault triggers at the first doStep starting at t >= fault_time", "s"),
    Param("fault_mode", 0, "0 none, 1 Discard, 2 Error, 3 Fatal, 4 state becomes NaN, 5 abort() the process",
          integer=True, min=0, max=5),
)

MODELS: dict[str, ModelSpec] = {
    spec.name: spec
    for spec in (
        ModelSpec("four_state_fmi2", "2.0", "four_state", _PAPER, _X, _PAPER_DEPS, _EVENT_PARAMS,
                  headers=("four_state/paper_drift.h",)),
        ModelSpec("four_state_fmi3", "3.0", "four_state", _PAPER, _X, _PAPER_DEPS, _EVENT_PARAMS,
                  headers=("four_state/paper_drift.h",)),
        ModelSpec("rigid_body_fmi2", "2.0", "rigid_body", _RIGID, ("w1", "w2", "w3"), _ALL3, _RIGID_PARAMS,
                  state_unit="rad/s", rate_unit="rad/s2"),
        ModelSpec("rigid_body_fmi3", "3.0", "rigid_body", _RIGID, ("w1", "w2", "w3"), _ALL3, _RIGID_PARAMS,
                  state_unit="rad/s", rate_unit="rad/s2"),
        ModelSpec("actuator_fmi2", "2.0", "actuator", "an actuator tau = K u ahead of the paper plant, n = 4",
                  _X, ((),) * 4, (Param("K", 2.0, "actuator gain: tau_i = K*u_i"),), model_exchange=False,
                  gain=True),
        ModelSpec("faulty_fmi2", "2.0", "faulty", "the paper plant with an injected doStep fault", _X,
                  _PAPER_DEPS, _FAULT_PARAMS, model_exchange=False, headers=("four_state/paper_drift.h",)),
    )
}

# SI base-unit exponents of the units used above (for <UnitDefinitions>).
UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "1/rad": {"rad": -1},
}
