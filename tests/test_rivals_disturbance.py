"""Integral action removes a constant load, the LQR does not; anti-windup keeps the overshoot after saturation down.

The set point 0.5 from x(0) = 0 is the sinusoid reference with zero amplitude and offset 0.5 (a step at
t = 0), the constant load d = 0.5 the plants' ``d_amp cos(d_freq t)`` with ``d_freq = 0``: both within
the keys every tree has (the ``[reference] kind = "step"`` and ``[disturbance]`` tables are another
branch's).
"""

import dataclasses

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute

SET = dict(run__duration=30.0, run__record_every=1, plant__d_amp=0.5, plant__d_freq=0.0,
           reference__amplitude=(0.0, 0.0), reference__frequency=(0.0, 0.0), reference__phase=(0.0, 0.0),
           reference__offset=0.5)


def _linear(tmp_path, extra=""):
    p = tmp_path / "lin.toml"
    p.write_text('[plant]\nkind = "linear"\na = [[0.0, 1.0], [-2.0, -0.5]]\nb = [[2.0, 0.0], [0.5, 1.0]]\n'
                 f'x0 = [0.0, 0.0]\n{extra}')
    return sc.load(p).replace(**SET)


def _late_error(scen, kind):
    summary, rec, outcome, _ = execute(scen.replace(controller__kind=kind), 0)
    assert outcome.status == "truncated"
    return np.max(np.abs(rec.e[rec.t >= 20.0]))


@pytest.mark.parametrize("plant", ["linear", "paper"])
def test_integral_action_rejects_a_constant_load(tmp_path, plant):
    scen = _linear(tmp_path) if plant == "linear" else sc.Scenario().replace(plant__x0=(0.0,) * 4, **SET)
    tol = 1e-6 if plant == "linear" else 1e-3
    errors = {kind: _late_error(scen, kind) for kind in ("lqr", "lqi", "pid")}
    assert errors["lqi"] <= tol and errors["pid"] <= tol, errors
    assert errors["lqr"] > 100 * tol, errors          # the proportional law keeps an offset


@pytest.mark.parametrize("kind", ["lqi", "pid"])
@pytest.mark.parametrize("rule", ["freeze", "back-calculation"])
def test_anti_windup_keeps_the_overshoot_below_the_unprotected_run(tmp_path, kind, rule):
    scen = _linear(tmp_path, "u_min = [-0.6]\nu_max = [0.6]\n").replace(run__duration=15.0, plant__d_amp=0.0)
    over = {}
    for aw in (rule, "none"):
        table = dataclasses.replace(getattr(scen.controller, kind), anti_windup=aw, k_aw=5.0)
        s, rec, outcome, _ = execute(scen.replace(controller__kind=kind, **{f"controller__{kind}": table}), 0)
        assert outcome.status == "truncated" and s["clipped_samples"] > 100       # it did saturate
        over[aw] = np.max(rec.x - 0.5)
    assert over[rule] < over["none"], over
