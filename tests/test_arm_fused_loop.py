"""Issue 27: the two-link arm and the second-order law behind an input map in the fused loop.

The fused loop (:mod:`cosim.loop.fused`, the arm's record in :mod:`cosim.loop.fused_plants`, the map
in :mod:`cosim.loop.fused_inputs`) must give the generic master's numbers bit for bit: every
recorded series, the companions' ``v`` and ``clipped``, the summary's figures, the controller's θ̂.
Cases: ``scenarios/arm.toml`` (``B = M̂(q_home)⁻¹`` told to the controller) for Lb-KAN, Lb-DNN and
Lb-LSTM over several seeds; the arm with actuator limits that bind (the clipped channels, the freeze
rule, the time in saturation); an order-2 linear plant whose input map is not the identity.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from tests.test_order2_law import mechanical

ARM = Path(__file__).resolve().parents[1] / "scenarios" / "arm.toml"
FIGURES = ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss", "theta_norm_max", "control_effort", "u_variation",
           "steady_error", "saturation_time", "steps", "status")


def arm(**run) -> sc.Scenario:
    return sc.load(ARM).replace(run__duration=0.4, run__steady_from=0.2, run__record_every=3,
                                run__snapshot_every=0.1, **run)


def assert_same(scen: sc.Scenario, seed: int, kind: str, exact_f: bool = True):
    """The fused and the generic run of (scen, seed, kind): equal bit for bit; returns the fused summary.

    ``exact_f = False``: the drift ``f`` (and ``rms_f``) to 1e-15 only, for the linear plant, whose
    Python drift is NumPy's ``A @ x`` where the fused loop sums each row (as tests/test_order2_law.py).
    """
    fast, rec_f, _, st_f = execute(scen, seed, kind=kind)
    slow, rec_g, _, st_g = execute(scen, seed, kind=kind, fast=False)
    assert (fast["loop"], fast["loop_reason"], slow["loop"]) == ("fused", "", "generic")
    a, b = rec_f.arrays(), rec_g.arrays()
    assert set(a) == set(b) and {"r", "f", "u"} <= set(a)
    for key in a:
        if key == "f" and not exact_f:
            assert np.allclose(a[key], b[key], rtol=1e-15, atol=1e-15)
            continue
        assert np.array_equal(a[key], b[key]), key
    for key in ("theta", "eta_min", "eta_max"):
        if key in rec_g.snapshots():
            assert np.array_equal(rec_f.snapshots()[key], rec_g.snapshots()[key]), key
    (io_f,), (io_g,) = rec_f.companions, rec_g.companions      # the input map's v and clipped
    for key in ("v", "clipped"):
        assert np.array_equal(io_f.arrays()[key], io_g.arrays()[key]), key
    for key in FIGURES + ("clipped_samples", "clipped_per_input"):
        if key in ("rms_f", "rms_f_ss") and not exact_f:
            assert fast[key] == pytest.approx(slow[key], rel=1e-13), key
            continue
        assert fast[key] == slow[key] or (fast[key] != fast[key] and slow[key] != slow[key]), key
    assert np.array_equal(st_f.controller.get_params(), st_g.controller.get_params())
    # θ̂ is equal; its norm is NumPy's after the fused loop (sync_after_kernel), the kernel's in the
    # generic one: the last bit may differ, as for the first-order loop (tests/test_fastpath.py)
    assert fast["theta_norm_final"] == pytest.approx(slow["theta_norm_final"], rel=1e-15)
    assert np.array_equal(st_f.controller.v, st_g.controller.v)
    return fast, a, io_f.arrays()


@pytest.mark.parametrize("kind", ["lbkan", "lbdnn", "lblstm"])
def test_the_arm_scenario_fused_equals_generic(kind):
    for seed in (0, 1, 2):
        fast, a, io = assert_same(arm(), seed, kind)
        assert fast["clipped_samples"] == 0 and not io["clipped"].any()
        # the applied torque is B⁻¹ v (the scenario's input_matrix), not the law's v
        b = np.array(arm().plant.input_matrix)
        assert np.allclose(b @ a["u"].T, io["v"].T, rtol=1e-12, atol=1e-9)


def test_the_arm_with_binding_limits_fused_equals_generic():
    scen = arm().replace(plant__u_min=(-3.0, -1.0), plant__u_max=(3.0, 1.0))
    fast, a, io = assert_same(scen, 4, "lbkan")
    assert fast["clipped_samples"] > 0 and io["clipped"].any() and fast["saturation_time"] > 0
    assert np.all(np.abs(a["u"]) <= np.array([3.0, 1.0]))


def test_an_order2_linear_plant_with_an_input_map_fused_equals_generic():
    scen = sc.from_dict(mechanical(1e-3, 0.5, "lbkan"))      # b's lower block [[2, 0.5], [0, 1.5]]: u = B⁻¹ v
    assert not scen.plant.actuation().identity
    for kind in ("lbkan", "lblstm"):
        fast, a, io = assert_same(scen, 3, kind, exact_f=False)
        b = np.array([[2.0, 0.5], [0.0, 1.5]])
        assert np.allclose(b @ a["u"].T, io["v"].T, rtol=1e-12, atol=1e-12)


def test_the_first_order_law_behind_a_map_keeps_the_generic_loop():
    summary, _, _, _ = execute(sc.Scenario().replace(run__duration=0.05, plant__u_min=(-9.0,)), 0)
    assert summary["loop"] == "generic"
    assert summary["loop_reason"] == ("input map or actuator limits ([plant] u_min, u_max, input_*): applied by "
                                      "the generic loop")
