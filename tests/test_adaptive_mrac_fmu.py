"""MRAC in the compiled FMU loop (cosim/loop/fmu_fast.py) against the generic master, with the input map and
limits inside its step (lbkan_fmu.mrac_kernels.mrac_step_actuated) and without."""

from __future__ import annotations

import pytest

from lbkan_fmu import registry
from tests.test_fmu_compiled import _both, _scenario, assert_same

MRAC = next(k.name for k in registry.KINDS if k.role == registry.ADAPTIVE)


@pytest.mark.parametrize("plant", ["", "input_scale = [0.5]\ninput_offset = [0.05]\nu_min = [-3.0]\nu_max = [3.0]\n"])
def test_mrac_in_the_compiled_fmu_loop_is_the_generic_loop(fmu_dir, tmp_path, plant):
    scen = _scenario(tmp_path, fmu_dir["four_state_fmi2"], "cs", plant=plant)
    scen = scen.replace(controller__kind=MRAC)
    compiled, generic = _both(scen)
    assert compiled[0]["loop"] == "fmu-compiled", compiled[0]["loop_reason"]
    assert generic[0]["loop"] == "generic" and compiled[3].status == "truncated"
    assert_same(compiled, generic)
    for key in ("rms_em", "rms_em_ss"):
        assert compiled[0][key] == generic[0][key], key
    if plant:
        assert compiled[0]["clipped_samples"] == generic[0]["clipped_samples"] > 0
