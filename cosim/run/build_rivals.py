"""Building the linear rivals (``lqi``, ``pid``, ``place``, ``gain_scheduled``) from a scenario and its plant.

:func:`linear_model` is the one linearisation every one of them starts from (the plant as seen
in ``v``, through its input map, like the LQR's); the design rules are in
:mod:`lbkan_fmu.linear.rival_designs`.  The builder of each config table is found by the table's type,
so no kind is named here.  Each controller carries its per-channel margins
(:mod:`lbkan_fmu.linear.margins`) for the summary.
"""

from __future__ import annotations

import numpy as np

from cosim.config import rivals as cfgs
from cosim.config.adaptive import HinfConfig
from cosim.errors import ConfigError


def linear_model(scenario, plant, x_op=()):
    """``(A, B, f_op, x_op)`` of ``plant`` at ``x_op`` seen in ``v`` (:func:`lbkan_fmu.linear.design_model.model_for_plant`)."""
    from lbkan_fmu.linear.design_model import model_for_plant

    act = scenario.plant.actuation()
    if not act.identity:        # designed on the plant as seen in v, like every controller's output
        from lbkan_fmu.actuation_kernels import InputMappedPlant

        plant = InputMappedPlant(plant, act)
    return model_for_plant(plant, scenario.run.step, np.array(x_op, dtype=float) if len(x_op) else None)


def _weight(values, n: int):
    arr = np.array(values, dtype=float)
    return arr if arr.size == n else arr[0]


def _key(scenario, kind: str, key: str) -> str:
    return f"{scenario.source}: controller.{kind}.{key}"


def _lqi(scenario, kind, q, plant):
    from lbkan_fmu.linear import rival_designs as rivals

    A, B, f_op, x_op = linear_model(scenario, plant, q.x_op)
    n = A.shape[0]
    return rivals.lqi(A, B, f_op, x_op, scenario.run.step, _weight(q.q, n), _weight(q.r, n), _weight(q.q_i, n),
                      q.feedforward, q.anti_windup, q.k_aw), A, B


def _pid(scenario, kind, q, plant):
    from lbkan_fmu.linear import rival_designs as rivals

    A, B, f_op, x_op = linear_model(scenario, plant, q.x_op)
    n = A.shape[0]
    kd = rivals.per_channel(q.kd or (0.0,), n, _key(scenario, kind, "kd"))
    if q.kp or q.ki:
        kp = rivals.per_channel(q.kp or (0.0,), n, _key(scenario, kind, "kp"))
        ki = rivals.per_channel(q.ki or (0.0,), n, _key(scenario, kind, "ki"))
    else:
        kp, ki, kd = rivals.pid_gains(A, B, q.bandwidth, q.zeta, kd)
    return rivals.pid(A, B, f_op, x_op, scenario.run.step, kp, ki, kd, q.n_filter, q.feedforward, q.anti_windup,
                      q.k_aw), A, B


def _place(scenario, kind, q, plant):
    from lbkan_fmu.linear import rival_designs as rivals

    A, B, f_op, x_op = linear_model(scenario, plant, q.x_op)
    poles = q.poles if q.poles else rivals.bandwidth_poles(A.shape[0], q.bandwidth)
    return rivals.place(A, B, f_op, x_op, scenario.run.step, poles, q.feedforward,
                        key=_key(scenario, kind, "poles")), A, B


def schedule_range(scenario, index: int) -> tuple[float, float]:
    """The range ``xd[index]`` can take along the scenario's reference: ``offset ± max |amplitude|``
    (every sinusoid a draw can give), widened to every level of a step reference."""
    r = scenario.reference
    amp = max(abs(a) for a in r.amplitude)
    lo, hi = r.offset - amp, r.offset + amp
    steps = r.step_schedule(scenario.plant.n) if hasattr(r, "step_schedule") else ()
    if steps:
        levels = [r.offset + v for v in steps[index][1]] + [r.offset]
        lo, hi = (min(levels), max(levels)) if r.kind == "step" else (min(lo, *levels), max(hi, *levels))
    return lo, hi


def _gain_scheduled(scenario, kind, q, plant):
    from lbkan_fmu.linear import rival_designs as rivals

    n = scenario.plant.n
    if q.index >= n:
        raise ConfigError(f"{_key(scenario, kind, 'index')}: expected a component in [0, {n}), got {q.index}")
    grid = np.array(q.grid, dtype=float)
    if not grid.size:
        lo, hi = schedule_range(scenario, q.index)
        grid = np.linspace(lo, hi, q.points) if hi > lo and q.points > 1 else np.array([lo])
    base = np.array(q.x_op, dtype=float) if q.x_op else np.zeros(n)
    if base.shape != (n,):
        raise ConfigError(f"{_key(scenario, kind, 'x_op')}: expected {n} values, got {base.size}")
    models = []
    for s in grid:
        x_op = base.copy()
        x_op[q.index] = s
        models.append(linear_model(scenario, plant, tuple(x_op)))
    law = rivals.gain_scheduled(models, grid, q.index, scenario.run.step, _weight(q.q, n), _weight(q.r, n),
                                q.feedforward)
    return law, models[0][0], models[0][1]


def _hinf(scenario, kind, q, plant):
    from lbkan_fmu.linear.hinf import hinf_law

    A, B, f_op, x_op = linear_model(scenario, plant, q.x_op)
    try:
        law = hinf_law(A, B, scenario.run.step, q.bandwidth, q.margin, q.effort, q.shift, q.feedforward, f_op, x_op,
                       name=kind)
    except ConfigError as exc:
        raise ConfigError(f"{scenario.source}: controller.{kind}: {str(exc).removeprefix('hinf: ')}") from None
    return law, A, B


#: The design of each rival's config table.
DESIGNS = {cfgs.LQIConfig: _lqi, cfgs.PIDConfig: _pid, cfgs.PlaceConfig: _place,
           cfgs.GainScheduledConfig: _gain_scheduled, HinfConfig: _hinf}


def build_rival(scenario, kind: str, plant):
    """The controller ``kind`` (a table of :data:`DESIGNS`) as a :class:`lbkan_fmu.linear.shell.LawController`
    with its ``margins``; ``None`` when its table is not one of these (the LQR's)."""
    from lbkan_fmu.linear.margins import channel_margins
    from lbkan_fmu.linear.shell import LawController

    q = getattr(scenario.controller, kind)
    design = DESIGNS.get(type(q))
    if design is None:
        return None
    law, A, B = design(scenario, kind, q, plant)
    ctrl = LawController(law)
    ctrl.margins = channel_margins(A, B, law)
    return ctrl


def lqr_margins(ctrl) -> None:
    """Set the LQR's ``margins`` on the model its gain was designed on (``ctrl.design_model``)."""
    from lbkan_fmu.linear.margins import channel_margins

    ctrl.margins = channel_margins(*ctrl.design_model, ctrl.law)
