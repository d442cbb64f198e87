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
    50 + k   Integer/Int32 parameters: integrator, n_substeps, then model-specific (60 + k, 70 + k, ...
             for a model with more than 10, 20, ... Real parameters: the arm)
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
    # A second-order (mechanical) plant: states [q; qdot], its own right-hand side (model_rhs),
    # one input per position named by ``inputs`` (in ``input_unit``), the drift outputs f = [qdot; f(q, qdot)].
    second_order: bool = False
    inputs: tuple[str, ...] = ()        # empty: u1..un on der(x_i)
    input_unit: str | None = None
    velocity_unit: str | None = None    # unit of qdot (state_unit is then the positions')

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.inputs or tuple(f"u{i + 1}" for i in range(self.n))

    def der_deps(self) -> tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]:
        """Per der(x_i): the 0-based states and inputs it depends on."""
        every = tuple(range(self.n)), tuple(range(len(self.input_names)))
        if not self.second_order:
            return tuple((every[0], (i,)) for i in range(self.n))
        half = self.n // 2
        return tuple(((half + i,), ()) for i in range(half)) + (every,) * half

    def real_params(self) -> tuple[Param, ...]:
        common = (
            Param("d_amp", 0.1, "disturbance amplitude: d_i(t) = d_amp*cos(d_freq*t) on every "
                  + ("acceleration" if self.second_order else "state"), self.rate_unit),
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
                         f"state {s}; its start value is the initial state", self.state_unit_of(i)))
        for i, s in enumerate(() if self.gain else self.states):
            v.append(Var(f"der({s})", 11 + i, "DERIVATIVE", i, "local", "continuous", "calculated", None,
                         self._der_text(i), self._der_unit(i), derivative_of=1 + i))
        for i, name in enumerate(self.input_names):
            held = (f"command u{i + 1} of the gain" if self.gain else f"torque on joint {i + 1}, held over a "
                    f"communication step" if self.second_order else f"input on der({self.states[i]}), held over a "
                    f"communication step")
            v.append(Var(name, 21 + i, "INPUT", i, "input", "continuous", None, 0.0, held,
                         self.input_unit or self.rate_unit))
        for i in range(self.n):
            if self.gain:
                v.append(Var(f"tau{i + 1}", 31 + i, "OUTPUT", i, "output", "continuous", "calculated", None,
                             f"tau{i + 1} = K*u{i + 1} (direct feed-through)", self.rate_unit))
                continue
            v.append(Var(f"f{i + 1}", 31 + i, "OUTPUT", i, "output", "continuous", "calculated", None,
                         f"true drift f_{i + 1}(x) at the current state" + (" (der with zero torque and d)"
                                                                           if self.second_order else ""),
                         self._der_unit(i)))
        for k, p in enumerate(self.real_params()):
            v.append(Var(p.name, 41 + k, "REAL_PARAM", k, "parameter", "fixed", "exact", float(p.start),
                         p.description, p.unit))
        int_base = 50 + 10 * ((len(self.real_params()) - 1) // 10)     # past the Real parameters
        for k, p in enumerate(self.int_params()):
            v.append(Var(p.name, int_base + 1 + k, "INT_PARAM", k, "parameter", "fixed", "exact", int(p.start),
                         p.description, None, True, p.min, p.max))
        return v

    def _der_text(self, i: int) -> str:
        if not self.second_order:
            return f"F_{i + 1}(t, x) = f_{i + 1} + u{i + 1} + d(t)"
        half = self.n // 2
        if i < half:
            return f"velocity {self.states[half + i]}"
        return f"acceleration of joint {i - half + 1}: (M(q)^-1 (tau - C qdot - G - F qdot))_{i - half + 1} + d(t)"

    def _der_unit(self, i: int) -> str | None:
        """The unit of der(x_i) (a second-order plant's positions: their rates are the velocities' unit)."""
        return self.rate_unit if not self.second_order or i >= self.n // 2 else self.state_unit_of(i + self.n // 2)

    def state_unit_of(self, i: int) -> str | None:
        if self.second_order and i >= self.n // 2:
            return self.velocity_unit
        return self.state_unit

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

#: The arm's parameters, in the order of the arm FMUs' and of plants/arm_model.py's parameter array
#: (which reads its names and defaults here: this module imports nothing but the standard library).
ARM_PARAMS = (
    Param("m1", 1.0, "mass of link 1", "kg"),
    Param("m2", 0.8, "mass of link 2 (nominal: times payload)", "kg"),
    Param("l1", 0.5, "length of link 1", "m"),
    Param("lc1", 0.25, "distance of link 1's centre of mass from joint 1", "m"),
    Param("lc2", 0.2, "distance of link 2's centre of mass from joint 2", "m"),
    Param("i1", 0.02, "moment of inertia of link 1 about its centre of mass", "kg.m2"),
    Param("i2", 0.01, "moment of inertia of link 2 about its centre of mass", "kg.m2"),
    Param("g", 9.81, "gravitational acceleration (along -y; q1 from the horizontal)", "m/s2"),
    Param("fv1", 0.1, "viscous friction of joint 1", "N.m.s/rad"),
    Param("fv2", 0.1, "viscous friction of joint 2", "N.m.s/rad"),
    Param("payload", 1.0, "payload factor: link 2's mass is payload*m2 (its inertia I2 unchanged)"),
)
_ARM = "two-link planar arm M(q) qddot + C(q, qdot) qdot + G(q) + F qdot = tau, x = [q; qdot], 2 torques"
#: der(q_i) depends on dq_i; the accelerations and the drift's lower half on every state.
_ARM_DEPS = ((2,), (3,), (0, 1, 2, 3), (0, 1, 2, 3))
_ARM_SPEC = dict(params=ARM_PARAMS, state_unit="rad", velocity_unit="rad/s", rate_unit="rad/s2",
                 second_order=True, inputs=("tau1", "tau2"), input_unit="N.m")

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
        ModelSpec("arm_fmi2", "2.0", "arm", _ARM, ("q1", "q2", "dq1", "dq2"), _ARM_DEPS, **_ARM_SPEC),
        ModelSpec("arm_fmi3", "3.0", "arm", _ARM, ("q1", "q2", "dq1", "dq2"), _ARM_DEPS, **_ARM_SPEC),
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
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}
