"""The builder of the mechanical rivals (:data:`lbkan_fmu.registry.MECHANICAL`): computed torque, PD + ff.

The composition root's part for them: the gains from the kind's table
(:mod:`cosim.config.mechanical`), and for computed torque the nominal arm model
(:func:`plants.arm_model.nominal_terms` of ``[plant.arm]`` with ``payload = 1``), injected as a
function — :mod:`lbkan_fmu` imports no plant.  A plant input map (``input_matrix`` B:
``τ = B⁻¹ v + offset``, or ``input_scale``) is undone inside that function, so that the torque the
plant gets is the computed-torque law's.
"""

from __future__ import annotations

import numpy as np

from cosim.config import scenario as sc
from cosim.config.mechanical import ComputedTorqueConfig
from cosim.errors import ConfigError


def nominal_model(scenario: sc.Scenario):
    """``x ↦ (M̂(q), ĥ(q, q̇))`` of the scenario's nominal arm, as the controller's output sees it.

    ``ĥ = Ĉ q̇ + Ĝ + F̂ q̇``; with an input map ``u = T⁻¹ v + offset`` both are premultiplied by ``T``
    (``B``, or ``diag(1/input_scale)``) and ``ĥ`` has the offset taken off first.
    """
    from functools import partial

    from plants.arm_model import arm_params, nominal_terms

    p = scenario.plant
    params = arm_params(**dict(zip(p.arm.names(), p.arm.nominal().params())))
    terms = partial(nominal_terms, params)
    act = p.actuation().params
    n = p.n_u
    if act.binv.size:
        t = np.array(p.input_matrix, dtype=float)
    else:
        t = np.diag(1.0 / act.scale)
    if np.array_equal(t, np.eye(n)) and not act.offset.any():
        return terms
    offset = act.offset

    def mapped(x):
        m, h = terms(x)
        return t @ m, t @ (h - offset)
    return mapped


def build_mechanical(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    """Computed torque or PD + ff, by the class of the kind's table; a ConfigError naming the key."""
    from cosim.config.schema import FieldError
    from lbkan_fmu.mechanical import ComputedTorque, PDFeedforward

    cfg, n = getattr(scenario.controller, kind), scenario.plant.n_u
    try:
        kp, kd = cfg.gains(n)
    except FieldError as exc:
        raise ConfigError(f"{scenario.source}: controller.{kind}.{exc.key}: {exc}") from None
    if getattr(scenario.plant, "order", 1) != 2 or scenario.plant.n != 2 * n:
        raise ConfigError(f"{scenario.source}: controller.kind: {kind} controls a second-order plant "
                          f"([plant] order = 2, x = [q; q̇]), got order {getattr(scenario.plant, 'order', 1)}")
    if isinstance(cfg, ComputedTorqueConfig):
        if n != 2:
            raise ConfigError(f"{scenario.source}: controller.kind: {kind} has the nominal model of the two-link "
                              f"arm ([plant.arm]): 2 inputs, got {n}")
        return ComputedTorque(nominal_model(scenario), kp, kd, name=kind)
    return PDFeedforward(kp, kd, name=kind)
