"""Test signals on FMU plants: the disturbance injected after the limits (``u_fmu = clip(B⁻¹ v + offset) +
B⁻¹ d``), measurement noise and the new references, the compiled FMU loop equal to the generic one."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.config.disturbance import DisturbanceConfig
from cosim.run.runner import execute
from tests.scenario_text import paper_fmu
from tests.test_fmu_compiled import _both, assert_same

X0 = "x0 = [0.3, -0.2, 0.1, 0.4]\n"


def _scenario(tmp_path, fmu, interface="me", plant="", tail="", start="d_amp = 0.0") -> sc.Scenario:
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu, 1.0, interface=interface, record_every=1) + X0 + plant
                    + f"[plant.start_values]\n{start}\n{tail}")
    return sc.load(path)


@pytest.mark.parametrize("tail", [
    '[disturbance]\nkind = "noise"\nstd = [0.3]\nbandwidth = 20.0\n',
    '[disturbance]\nkind = "step"\nlevel = [0.5, -0.5, 0.2, 0.0]\ntime = 0.3\n'
    '[reference]\nkind = "step"\ntimes = [0.2]\nlevels = [0.5]\n',
    '[disturbance]\nkind = "sinusoid"\namplitude = [0.2]\nfrequency = [4.0]\n'
    '[reference]\nkind = "multisine"\namplitudes = [0.5, 0.1]\nfrequencies = [1.0, 7.0]\nphases = [0.0, 0.3]\n',
], ids=["noise", "step", "sinusoid"])
def test_compiled_fmu_loop_equals_generic(fmu_dir, tmp_path, tail):
    plant = "input_scale = [0.5]\ninput_offset = [0.01]\nu_max = [6.0]\nu_min = [-6.0]\n"
    scen = _scenario(tmp_path, fmu_dir["four_state_fmi2"], plant=plant, tail=tail)
    compiled, generic = _both(scen.replace(run__measurement_noise=0.02) if "noise" in tail else scen)
    assert compiled[0]["loop"] == "fmu-compiled" and generic[0]["loop"] == "generic"
    assert "d" in compiled[1] and np.any(compiled[1]["d"] != 0.0)
    assert_same(compiled, generic)


def test_the_fmu_default_is_no_disturbance(fmu_dir, tmp_path):
    s = _scenario(tmp_path, fmu_dir["four_state_fmi2"])
    assert s.applied_disturbance().kind == "none"
    summary, rec, _, setup = execute(s, 0)
    assert setup.inject is None and not rec.arrays()["d"].any()


def test_injected_constant_load_equals_the_built_in_plant(fmu_dir, tmp_path):
    """The paper FMU (its own d off) with an injected constant d, integrated by our RK4 (me), is the
    built-in plant with that constant d in its derivative: d held over the step is d at every stage."""
    tail = '[disturbance]\nkind = "constant"\nlevel = [0.4, -0.3, 0.2, 0.1]\n'
    fmu = execute(_scenario(tmp_path, fmu_dir["four_state_fmi2"], tail=tail), 0)
    builtin = sc.Scenario().replace(run__duration=1.0, run__record_every=1, plant__x0=[0.3, -0.2, 0.1, 0.4],
                                    disturbance=DisturbanceConfig(kind="constant", level=(0.4, -0.3, 0.2, 0.1)))
    ref = execute(builtin, 0)
    a, b = fmu[1].arrays(), ref[1].arrays()
    assert fmu[0]["loop"] == "fmu-compiled" and ref[0]["loop"] == "fused"
    np.testing.assert_array_equal(a["d"], b["d"])
    np.testing.assert_allclose(a["x"], b["x"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a["u"], b["u"], rtol=1e-9, atol=1e-9)       # recorded u: without d


def test_the_injection_goes_through_b_inverse_after_the_limits(fmu_dir, tmp_path):
    """u_fmu = clip(B⁻¹ v + offset) + B⁻¹ d: with u clipped at ±0.05 and B⁻¹ = 0.5, a constant d = 1
    moves the state as u = clip(...) + 0.5 would; the recorded u stays inside the limits."""
    plant = "input_scale = [0.5]\nu_max = [0.05]\nu_min = [-0.05]\n"
    tail = '[disturbance]\nkind = "constant"\nlevel = [1.0]\n[controller]\nkind = "lbkan"\n'
    s = _scenario(tmp_path, fmu_dir["four_state_fmi2"], plant=plant, tail=tail)
    summary, rec, _, setup = execute(s, 0)
    a = rec.arrays()
    assert np.all(np.abs(a["u"]) <= 0.05 + 1e-15) and summary["clipped_samples"] > 0
    np.testing.assert_array_equal(setup.inject.binv, np.diag([0.5] * 4))
    np.testing.assert_array_equal(setup.inject(0.0, np.full(4, 0.05)), np.full(4, 0.55))
