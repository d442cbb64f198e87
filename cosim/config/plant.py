"""``[plant]`` of a scenario: the plant, its initial state and, for an FMU, its variables."""

from __future__ import annotations

from dataclasses import dataclass, field

from cosim.config.mechanical import ArmConfig
from cosim.config.schema import FieldError, need, need_span

def one_or(n: int) -> str:
    """``"1 or 3 values"``, or ``"1 value"`` when n is 1 (not "1 or 1 values")."""
    return "1 value" if n == 1 else f"1 or {n} values"


#: The plant kinds: the three built in, an FMU, and an SSP system of FMUs.
KINDS = ("four_state", "linear", "arm", "fmu", "ssp")
#: The kinds made of FMUs (their variables are named: ``inputs``, ``states``, ``drift``, ``observe``).
FMU_KINDS = ("fmu", "ssp")
#: How an SSP system's components are coupled (:mod:`plants.ssp.system`).
COUPLINGS = ("gauss-seidel", "jacobi")

#: Substeps per communication step: far above any real use, a typo cannot ask for hours per step.
MAX_SUBSTEPS = 10_000


@dataclass(frozen=True)
class PlantConfig:
    """``[plant]``: the plant and its initial state.

    ``kind``: ``"four_state"`` (the paper plant, built in), ``"linear"`` (the
    built-in linear plant ``ẋ = A x + B u + d(t)``, :class:`plants.linear.LinearPlant`,
    with ``a`` the n×n matrix A and ``b`` the n×n invertible matrix B, as
    lists of rows; the input map then defaults to ``u = B⁻¹ v``, so the
    controller sees ``ẋ = A x + v + d``, unless ``input_matrix`` or
    ``input_scale`` is given), ``"arm"`` (the built-in two-link arm,
    :class:`plants.arm.ArmPlant`, second order: x = ``[q1, q2, q̇1, q̇2]``,
    inputs the torques ``τ1, τ2``, its parameters the table ``arm``,
    :class:`cosim.config.mechanical.ArmConfig`, which is also the nominal
    model a model-based controller is given, with ``payload = 1``) or ``"fmu"``.
    ``integrator``: ``"euler"`` or ``"rk4"`` with ``n_substeps`` per
    communication step (the built-in plant, and model-exchange FMUs, which
    the master integrates).  ``d_amp``, ``d_freq``: the built-in plant's
    disturbance ``d_amp cos(d_freq t)``.  ``x0``: a fixed initial state,
    ``"draw"`` to draw ``x(0) ~ U(x0_low, x0_high)^n`` from the seed,
    ``"fmu"`` to keep an FMU's own initial state, or empty for the default
    (draw; for an FMU whose measured outputs are calculated, its own state).

    For ``kind = "fmu"``: ``fmu`` the file (relative to the scenario file);
    ``inputs`` the FMU variables the controller drives (u), ``states`` the
    variables it measures (x), as many as inputs (both may be empty with
    ``[controller] kind = "none"``); ``drift`` optional FMU outputs giving
    the true f(x) (for ``rms_f``); a name is a variable, or an element of an
    FMI 3.0 array (``y[2]``, ``A[2,3]``, 1-based, row-major);
    ``interface``: ``"cs"``, ``"me"`` or ``"auto"`` (co-simulation when
    offered); ``start_values`` a table of parameters and start values by
    variable name (an array as nested lists); ``x0_parameters`` the
    parameters that receive x(0) (default: the states' own start values),
    n values in all, an array counting by its elements; ``observe`` further
    outputs recorded into the time series (numeric and Boolean; String and
    Binary changes go to ``fmu.log``); ``observe_nonfinite``: ``"fail"`` (the
    default) ends the run failed at the first NaN or infinite observed output,
    naming it, ``"allow"`` records it as it is; ``event_tolerance`` the width (s) to
    which a model-exchange state event is located; ``max_archive_mib``,
    ``max_archive_members``: extraction caps.

    Maps and limits (:mod:`lbkan_fmu.actuation`; any plant, except the state
    map: FMUs only): the controller's ``v`` is applied as ``u = B⁻¹ v +
    input_offset`` with ``input_matrix`` ``B`` (n×n, invertible), or as
    ``u_i = input_scale_i v_i + input_offset_i``; then clipped to ``[u_min,
    u_max]`` (per plant input, or one value for all); ``adapt_saturated``:
    ``"freeze"`` leaves clipped channels out of the Lyapunov-based update,
    ``"continue"`` adapts as if unclipped.  The measured state is ``x =
    state_scale · y + state_offset`` of the FMU's ``states`` ``y`` (``drift``
    outputs scaled the same way, x(0) mapped back).

    For ``kind = "ssp"`` (an SSP system of FMUs, :mod:`plants.ssp`): ``ssp``
    the ``.ssp`` zip or ``ssd`` the ``SystemStructure.ssd`` in its folder
    (one of the two, relative to the scenario file); ``inputs``, ``states``,
    ``drift``, ``observe`` name ``component.variable`` (split at the first
    dot, through sub-systems) or a connector of the system;
    ``start_values`` by ``component.variable``; ``coupling``:
    ``"gauss-seidel"`` (the components one after the other in the order of
    direct feed-through) or ``"jacobi"`` (all on the values of the step's
    start); ``override``: driven inputs whose connection is cut (a driven
    input also fed by a connection is refused otherwise); ``no_feedthrough``:
    outputs declared free of direct feed-through (a false algebraic loop);
    ``integrator``/``n_substeps``: the RK4 of its model-exchange components.
    ``order``: 1 (the paper's ``ẋ = f(x) + u``) or 2, a mechanical plant ``q̈ = f(q, q̇) + B τ + d``
    whose measured state is ``x = [q; q̇]`` (positions first) and whose n inputs are the forces or
    torques τ (docs/method.md, second-order plants).  For ``kind = "linear"`` and order 2, ``a`` is
    2n×2n with first n rows ``[0 I]`` and ``b`` 2n×n with first n rows zero (``q̇`` is the
    velocity); the controller's input map defaults to the lower block of ``b``.  For ``kind =
    "fmu"`` and order 2, ``positions`` and ``velocities`` name the FMU variables of q and q̇ (as many
    of each as ``inputs``) in place of ``states``; ``x0`` is then 2n values ``[q0; q̇0]``.
    """

    kind: str = "four_state"
    a: tuple[tuple[float, ...], ...] = ()
    b: tuple[tuple[float, ...], ...] = ()
    integrator: str = "rk4"
    n_substeps: int = 1
    d_amp: float = 0.1
    d_freq: float = 0.5
    x0: tuple[float, ...] | str = ()
    x0_low: float = -8.0
    x0_high: float = 8.0
    fmu: str = ""
    inputs: tuple[str, ...] = ()
    states: tuple[str, ...] = ()
    drift: tuple[str, ...] = ()
    interface: str = "auto"
    start_values: dict[str, float] = field(default_factory=dict)
    x0_parameters: tuple[str, ...] = ()
    observe: tuple[str, ...] = ()
    observe_nonfinite: str = "fail"
    event_tolerance: float = 1e-10
    max_archive_mib: float = 1024.0
    max_archive_members: int = 10_000
    input_matrix: tuple[tuple[float, ...], ...] = ()
    input_scale: tuple[float, ...] = ()
    input_offset: tuple[float, ...] = ()
    u_min: tuple[float, ...] = ()
    u_max: tuple[float, ...] = ()
    adapt_saturated: str = "freeze"
    state_scale: tuple[float, ...] = ()
    state_offset: tuple[float, ...] = ()
    ssp: str = ""
    ssd: str = ""
    coupling: str = "gauss-seidel"
    override: tuple[str, ...] = ()
    no_feedthrough: tuple[str, ...] = ()
    order: int = 1
    positions: tuple[str, ...] = ()
    velocities: tuple[str, ...] = ()
    arm: ArmConfig = field(default_factory=ArmConfig)

    def __post_init__(self):
        need(self.kind in KINDS, "kind", f"expected \"four_state\", \"linear\", \"arm\", \"fmu\" or \"ssp\", "
                                         f"got {self.kind!r}")
        need(self.order in (1, 2), "order", f"expected 1 or 2, got {self.order}")
        need(self.order == 1 or self.kind != "four_state", "order",
             "the four_state plant is first order (order = 1), got order = 2")
        if self.kind == "arm":      # second order by nature (a TOML order = 1 is refused as it is read)
            object.__setattr__(self, "order", 2)
        self._check_mechanical()
        self._check_linear()
        need(self.kind in ("arm", "fmu") or self.arm == ArmConfig(), "arm",
             f"applies to kind = \"arm\" (the arm) or \"fmu\" (an arm FMU's nominal model) only, got kind = "
             f"{self.kind!r}")
        need(self.integrator in ("euler", "rk4"), "integrator",
             f"expected \"euler\" or \"rk4\", got {self.integrator!r}")
        need(1 <= self.n_substeps <= MAX_SUBSTEPS, "n_substeps",
             f"expected an integer in [1, {MAX_SUBSTEPS}], got {self.n_substeps}")
        need(self.x0_low < self.x0_high, "x0_low", f"must be below x0_high ({self.x0_high}), got {self.x0_low}")
        need_span(self.x0_low, self.x0_high, "x0_low")
        need(self.interface in ("auto", "cs", "me"), "interface",
             f"expected \"auto\", \"cs\" or \"me\", got {self.interface!r}")
        need(self.max_archive_mib > 0 and self.max_archive_members > 0, "max_archive_mib", "expected limits > 0")
        need(not isinstance(self.x0, str) or self.x0 in ("draw", "fmu"), "x0",
             f"expected numbers, \"draw\" or \"fmu\", got {self.x0!r}")
        need(self.observe_nonfinite in ("fail", "allow"), "observe_nonfinite",
             f"expected \"fail\" or \"allow\", got {self.observe_nonfinite!r}")
        need(self.event_tolerance > 0, "event_tolerance", f"expected a number > 0, got {self.event_tolerance}")
        self.actuation()        # the maps and limits are checked here, at load
        for key in ("state_scale", "state_offset"):
            values = getattr(self, key)
            need(len(values) in (0, 1, self.n), key, f"expected {one_or(self.n)} (one per state), got {len(values)}")
        need(0.0 not in self.state_scale, "state_scale", f"expected non-zero values, got {list(self.state_scale)}")
        self._check_ssp()
        if self.kind in FMU_KINDS:
            need(self.kind == "ssp" or bool(self.fmu), "fmu", "expected the path of the FMU file for kind = \"fmu\"")
            need(len(self.drift) in (0, self.n), "drift",
                 f"expected none or one per state ({self.n}), got {len(self.drift)}")
        else:
            need(self.x0 != "fmu", "x0", "\"fmu\" keeps an FMU's own initial state; this plant is not an FMU")

    def _check_ssp(self) -> None:
        """``ssp`` xor ``ssd`` for ``kind = "ssp"``, and the SSP keys only there."""
        if self.kind != "ssp":
            for key in ("ssp", "ssd", "override", "no_feedthrough"):
                need(not getattr(self, key), key, f"applies to kind = \"ssp\" only, got kind = {self.kind!r}")
            need(self.coupling == "gauss-seidel", "coupling", f"applies to kind = \"ssp\" only, got kind = "
                                                             f"{self.kind!r}")
            return
        need(bool(self.ssp) != bool(self.ssd), "ssp", "expected one of ssp (the .ssp file) or ssd (the "
                                                     "SystemStructure.ssd in its folder) for kind = \"ssp\"")
        need(self.coupling in COUPLINGS, "coupling", f"expected \"gauss-seidel\" or \"jacobi\", got {self.coupling!r}")
        need(not self.fmu, "fmu", "applies to kind = \"fmu\"; an SSP system names its FMUs itself")

    def _check_mechanical(self) -> None:
        """``positions``/``velocities``: order-2 FMUs only, in place of ``states``, one of each per input."""
        if not (self.positions or self.velocities):
            need(not (self.order == 2 and self.kind == "fmu" and self.states), "states",
                 "an order-2 FMU plant names positions = [...] and velocities = [...] instead of states")
            return
        key = "positions" if self.positions else "velocities"
        need(self.kind == "fmu" and self.order == 2, key,
             f"applies to kind = \"fmu\" with order = 2 only, got kind = {self.kind!r}, order = {self.order}")
        need(not self.states, "states", "give positions and velocities, or states, not both")
        need(len(self.velocities) == len(self.positions), "velocities",
             f"expected one velocity per position ({len(self.positions)}), got {len(self.velocities)}")
        need(len(self.positions) == len(self.inputs), "positions",
             f"expected one position per input ({len(self.inputs)}: q̈ = f + B τ), got {len(self.positions)}")

    def _check_linear(self) -> None:
        """``a``, ``b`` square, of one size n, finite (the schema) and ``b`` invertible, for ``kind = "linear"``."""
        if self.kind != "linear":
            need(not self.a and not self.b, "a" if self.a else "b",
                 f"applies to kind = \"linear\" only, got kind = {self.kind!r}")
            return
        import numpy as np

        n = len(self.a)
        need(n >= 1 and all(len(row) == n for row in self.a), "a",
             f"expected a square matrix (n lists of n numbers), got rows of {[len(r) for r in self.a]}")
        if self.order == 2:
            self._check_linear2(np.array(self.a, dtype=float))
            return
        need(len(self.b) == n and all(len(row) == n for row in self.b), "b",
             f"expected a {n}x{n} matrix (the size of a), got rows of {[len(r) for r in self.b]}")
        need(np.linalg.cond(np.array(self.b)) <= 1e12, "b", "expected an invertible matrix (u = B⁻¹ v), got a "
                                                             "singular one")

    def _check_linear2(self, a) -> None:
        """Order 2: ``a`` 2m×2m with first rows ``[0 I]``, ``b`` 2m×m with first rows 0 and an invertible lower block."""
        import numpy as np

        n = len(self.a)
        need(n % 2 == 0, "a", f"expected a 2n x 2n matrix for order = 2 (x = [q; q̇]), got {n}x{n}")
        m = n // 2
        need(np.array_equal(a[:m], np.hstack([np.zeros((m, m)), np.eye(m)])), "a",
             f"expected the first {m} rows [0 I] for order = 2 (the derivative of q is q̇)")
        need(len(self.b) == n and all(len(row) == m for row in self.b), "b",
             f"expected a {n}x{m} matrix for order = 2 (2n rows, n inputs), got rows of {[len(r) for r in self.b]}")
        b = np.array(self.b, dtype=float)
        need(not b[:m].any(), "b", f"expected the first {m} rows zero for order = 2 (τ acts on q̈ only)")
        need(np.linalg.cond(b[m:]) <= 1e12, "b", "expected an invertible lower block (τ = B⁻¹ v), got a singular one")

    def check_actuated(self) -> None:
        """The Lyapunov-based and LQR controllers are fully actuated: one input per state, n >= 1."""
        if self.kind == "fmu" and self.order == 2:
            need(len(self.positions) >= 1, "positions", "expected the names of the FMU variables of q")
        elif self.kind in FMU_KINDS:
            need(len(self.states) >= 1, "states", "expected the names of the FMU variables the controller measures")
            need(len(self.inputs) == len(self.states), "inputs",
                 f"expected one input per state ({len(self.states)}): the controller is fully actuated, "
                 f"got {len(self.inputs)}")

    def actuation(self):
        """The input map and limits (:class:`lbkan_fmu.actuation.Actuation`); a FieldError naming the key."""
        from lbkan_fmu.actuation import Actuation
        from lbkan_fmu.errors import ConfigError

        matrix = self.input_matrix
        eye = tuple(tuple(float(i == j) for j in range(self.n_u)) for i in range(self.n_u))
        b = self.b[len(self.b) // 2:] if self.order == 2 else self.b     # order 2: q̈'s rows
        if self.kind == "linear" and not matrix and not self.input_scale and b != eye:
            matrix = b              # the controller sees ẋ = A x + v + d (order 2: q̈ = f + v + d): u = B⁻¹ v
        try:
            act = Actuation(self.n_u, matrix, self.input_scale, self.input_offset, self.u_min, self.u_max,
                            self.adapt_saturated)
            act.params
        except ConfigError as exc:
            key, _, message = str(exc).partition(": ")
            raise FieldError(key, message) from None
        return act

    def state_map(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(state_scale, state_offset)``, each n values (default 1 and 0)."""
        full = lambda v, d: tuple(v) * self.n if len(v) == 1 else (tuple(v) or (d,) * self.n)
        return full(self.state_scale, 1.0), full(self.state_offset, 0.0)

    @property
    def n_u(self) -> int:
        """The number of plant inputs."""
        if self.kind == "linear":
            return len(self.a) // self.order
        return 4 if self.kind == "four_state" else 2 if self.kind == "arm" else len(self.inputs)

    @property
    def system_file(self) -> str:
        """``kind = "ssp"``: the ``.ssp`` or ``.ssd`` file given."""
        return self.ssp or self.ssd

    @property
    def n(self) -> int:
        """The measured state's dimension (the input dimension too for order 1; ``2 n_u`` for order 2)."""
        if self.kind in ("four_state", "arm"):
            return 4
        return len(self.a) if self.kind == "linear" else len(self.measured)

    @property
    def n_q(self) -> int:
        """The number of channels the controller tracks: the positions for order 2, the states for order 1."""
        return self.n // self.order

    @property
    def measured(self) -> tuple[str, ...]:
        """An FMU's measured variables: ``states``, or ``positions + velocities`` (order 2)."""
        return self.states or (self.positions + self.velocities)
