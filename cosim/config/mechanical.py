"""The mechanical (order-2) pieces of a scenario: the arm's ``[plant.arm]`` and the tables of its rivals.

``[plant.arm]`` (:class:`ArmConfig`) holds the two-link arm's parameters (:mod:`plants.arm_model`,
docs/guide/arm.md): the true arm of ``[plant] kind = "arm"``, and the nominal model a model-based
controller is given — the same numbers with ``payload = 1`` (the payload is what the controller does
not know), for the built-in arm and for an arm FMU alike.  ``[controller.computed_torque]`` and
``[controller.pd_ff]`` (:class:`ComputedTorqueConfig`, :class:`PDFFConfig`) are the gains of
:mod:`lbkan_fmu.mechanical`.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields, replace

from cosim.config.schema import FieldError, need


@dataclass(frozen=True)
class ArmConfig:
    """``[plant.arm]``: the two-link arm (docs/guide/arm.md; the defaults are the arm FMUs').

    ``m1``, ``m2`` the links' masses (kg); ``l1`` link 1's length (m); ``lc1``, ``lc2`` the
    distances of the centres of mass from their joints (m); ``i1``, ``i2`` the moments of inertia (I1, I2)
    about the centres of mass (kg·m²); ``g`` gravity (m/s², along −y, ``q1`` from the horizontal);
    ``fv1``, ``fv2`` viscous joint friction (N·m·s/rad); ``payload`` the factor on link 2's mass of
    the true arm (its inertia ``i2`` unchanged).  A model-based controller (computed torque) is given
    these numbers with ``payload = 1``: for an arm FMU, this table is the nominal model (the FMU's
    own parameters are its ``start_values``).
    """

    m1: float = 1.0
    m2: float = 0.8
    l1: float = 0.5
    lc1: float = 0.25
    lc2: float = 0.2
    i1: float = 0.02
    i2: float = 0.01
    g: float = 9.81
    fv1: float = 0.1
    fv2: float = 0.1
    payload: float = 1.0

    def __post_init__(self):
        for key in ("m1", "m2", "l1", "lc1", "lc2", "i1", "i2", "payload"):
            need(getattr(self, key) > 0, key, f"expected a number > 0, got {getattr(self, key)}")
        for key in ("g", "fv1", "fv2"):
            need(getattr(self, key) >= 0, key, f"expected a number >= 0, got {getattr(self, key)}")

    @staticmethod
    def names() -> tuple[str, ...]:
        """The parameters in the order of :mod:`plants.arm_model`'s array."""
        return tuple(f.name for f in fields(ArmConfig))

    def params(self) -> tuple[float, ...]:
        """The parameter array of :func:`plants.arm_model.arm_params`, in its order."""
        return astuple(self)

    def nominal(self) -> "ArmConfig":
        """The model a controller is given: these numbers without the payload (``payload = 1``)."""
        return replace(self, payload=1.0)


def _one_or_n(values, n: int, key: str) -> None:
    need(len(values) in (1, n), key, f"expected 1 or {n} values (one per joint), got {len(values)}")


@dataclass(frozen=True)
class JointGains:
    """Diagonal gains of a second-order law: ``kp``, ``kd`` given, or ``K_p = ω²``, ``K_d = 2ζω``.

    ``bandwidth`` ω (rad/s) and ``damping`` ζ: one value or one per joint, > 0 (the error's
    characteristic polynomial ``s² + 2ζω s + ω²`` per joint).  ``kp``, ``kd``: the gains themselves
    (both or neither; they replace ``bandwidth`` and ``damping``).
    """

    bandwidth: tuple[float, ...] = (10.0,)
    damping: tuple[float, ...] = (1.0,)
    kp: tuple[float, ...] = ()
    kd: tuple[float, ...] = ()

    def __post_init__(self):
        for key in ("bandwidth", "damping", "kp", "kd"):
            values = getattr(self, key)
            need(all(v > 0 for v in values), key, f"expected values > 0, got {list(values)}")
        need(len(self.bandwidth) >= 1 and len(self.damping) >= 1, "bandwidth", "expected at least one value")
        need(bool(self.kp) == bool(self.kd), "kp" if not self.kp else "kd", "give both kp and kd, or neither")

    def check(self, n: int) -> None:
        """Each list has 1 or ``n`` values (n joints); a FieldError naming the key."""
        for key in ("bandwidth", "damping", "kp", "kd"):
            if getattr(self, key):
                _one_or_n(getattr(self, key), n, key)

    def gains(self, n: int):
        """``(K_p, K_d)``, each (n,)."""
        import numpy as np

        from lbkan_fmu.mechanical import gains_from_bandwidth

        self.check(n)
        if self.kp:
            return (np.broadcast_to(np.array(self.kp), (n,)).copy(), np.broadcast_to(np.array(self.kd), (n,)).copy())
        return gains_from_bandwidth(self.bandwidth, self.damping, n)


@dataclass(frozen=True)
class ComputedTorqueConfig(JointGains):
    """``[controller.computed_torque]``: ``τ = M̂(q)(q̈d − K_d ė − K_p e) + Ĉ q̇ + Ĝ + F̂ q̇`` (order 2).

    The nominal model is ``[plant.arm]`` with ``payload = 1``.  Gains: ``bandwidth`` ω and
    ``damping`` ζ per joint (``K_p = ω²``, ``K_d = 2ζω``), or ``kp`` and ``kd`` given.
    """


@dataclass(frozen=True)
class PDFFConfig(JointGains):
    """``[controller.pd_ff]``: PD + feedforward on ``[q; q̇]``, ``v = q̈d − K_d ė − K_p e`` (order 2).

    ``v`` reaches the plant through its input map (``[plant] input_matrix`` B: ``τ = B⁻¹ v``).
    Gains: ``bandwidth`` ω and ``damping`` ζ per joint (``K_p = ω²``, ``K_d = 2ζω``), or ``kp``
    and ``kd`` given.
    """


def check_mechanical(scenario) -> None:
    """Cross-table checks of a scenario: each order-2 rival's gains have 1 or n_q values (its table's
    keys named), and a mechanical rival as ``[controller] kind`` needs an order-2 plant."""
    from lbkan_fmu import registry

    p, ctrl = scenario.plant, scenario.controller
    for name in registry.tables():
        table = getattr(ctrl, name, None)
        if isinstance(table, JointGains):
            try:
                table.check(p.n_q if p.order == 2 else p.n_u)
            except FieldError as exc:
                raise FieldError(f"controller.{name}.{exc.key}", str(exc)) from None
    need(not registry.has_role(ctrl.kind, registry.MECHANICAL) or p.order == 2, "controller.kind",
         f"{ctrl.kind} controls a second-order plant ([plant] order = 2 or kind = \"arm\"), got order = {p.order}")
