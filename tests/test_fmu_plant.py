"""FMUPlant (plants/fmu/plant.py): the Plant contract, agreement with the built-in plant, FMU state, resources, info.

Temporary folders are redirected to a per-test folder (the ``tmp_root`` fixture of conftest.py)
so that every test can check that no extraction folder is left behind.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.loop.master import TRUNCATED, simulate
from cosim.loop.reference import Sinusoid
from lbkan_fmu.controller import LbKANController
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.kan import KAN
from plants import FourStatePlant, Plant, check_plant
from plants.fmu.plant import FMUPlant, FMUPlantOptions, fmu_info, format_fmu_info

from tests.fmu_plant_helpers import X, U, F, W, U3, X0, four_state, open_loop_worst, rewrite, solver_options, Recorder


# ---------------------------------------------------------------- contract and agreement

@pytest.mark.parametrize("name, kind, inputs, states, drift", [
    ("four_state_fmi2", "cs", U, X, F), ("four_state_fmi2", "me", U, X, F),
    ("four_state_fmi3", "cs", U, X, F), ("four_state_fmi3", "me", U, X, None),
    ("rigid_body_fmi2", "cs", U3, W, ("f1", "f2", "f3")), ("rigid_body_fmi3", "me", U3, W, None),
    ("faulty_fmi2", "auto", U, X, F),
])
def test_meets_the_plant_contract(fmu_dir, tmp_root, name, kind, inputs, states, drift):
    plant = FMUPlant(fmu_dir[name], inputs, states, drift, options=FMUPlantOptions(kind=kind))
    assert isinstance(plant, Plant)
    assert (plant.input_names, plant.output_names) == (inputs, states)
    check_plant(plant)
    assert list(tmp_root.iterdir()) == []


@pytest.mark.parametrize("name, kind, integrator, n_sub", [
    ("four_state_fmi2", "cs", "rk4", 1), ("four_state_fmi3", "cs", "rk4", 1),
    ("four_state_fmi2", "me", "rk4", 1), ("four_state_fmi3", "me", "rk4", 1),
    ("four_state_fmi2", "cs", "euler", 1), ("four_state_fmi3", "me", "euler", 1),
    ("four_state_fmi2", "me", "rk4", 3), ("four_state_fmi3", "cs", "rk4", 3),
])
def test_open_loop_matches_builtin_plant(fmu_dir, name, kind, integrator, n_sub):
    h, n_steps = 1e-3, 10_000
    ref = FourStatePlant(integrator=integrator, n_substeps=n_sub)
    us = np.random.default_rng(7).uniform(-3, 3, size=(n_steps, 4))
    with four_state(fmu_dir, name, kind, **solver_options(kind, integrator, n_sub)) as plant:
        worst, y, r = open_loop_worst(plant, ref, us, X0, h)
        assert worst <= 1e-12
        np.testing.assert_allclose(plant.drift(y), ref.drift(r), rtol=0, atol=1e-12)
        assert np.max(np.abs(y - X0)) > 0.1     # it really moved


def closed_loop(plant, n_steps=10_000, h=1e-3):
    kan = KAN((4, 6, 4, 4))
    ctrl = LbKANController(kan, h, kan.init_params(np.random.default_rng(0)))
    ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.3), np.full(4, 0.5))
    x0 = np.random.default_rng(0).uniform(-8, 8, size=4)
    rec = Recorder(n_steps)
    out = simulate(plant, ctrl, ref, 0.0, h, n_steps, observers=[rec], x0=x0)
    assert out.status == TRUNCATED and out.steps == n_steps and rec.status == TRUNCATED
    return rec.x


@pytest.fixture(scope="module")
def builtin_closed_loop():
    return closed_loop(FourStatePlant(integrator="rk4"))


@pytest.mark.parametrize("name, kind", [("four_state_fmi2", "cs"), ("four_state_fmi3", "cs"),
                                        ("four_state_fmi2", "me"), ("four_state_fmi3", "me")])
def test_closed_loop_lbkan_matches_builtin_plant(fmu_dir, builtin_closed_loop, name, kind):
    """The 10 s paper-like run (h = 1e-3, x0 ~ U(-8, 8) seed 0) with the FMU instead of the built-in plant."""
    with four_state(fmu_dir, name, kind) as plant:
        x = closed_loop(plant)
    assert np.max(np.abs(x - builtin_closed_loop)) <= 1e-9


def test_reset_is_repeatable_and_takes_t0(fmu_dir):
    with four_state(fmu_dir, t0=2.0) as plant:
        runs = []
        for _ in range(3):
            np.testing.assert_array_equal(plant.reset(X0), X0)
            runs.append([plant.step(2.0 + k * 0.01, 0.01, np.ones(4)).copy() for k in range(20)])
        assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[1], runs[2])
        ref = FourStatePlant(X0)
        ref.reset()
        for k in range(20):
            r = ref.step(2.0 + k * 0.01, 0.01, np.ones(4))
        np.testing.assert_array_equal(runs[0][-1], r)
        assert plant.reset(t0=0.0).tolist() == [0.0] * 4     # FMU start values when x0 is not given


def test_start_values_and_no_drift(fmu_dir):
    options = FMUPlantOptions(start_values={"c": 0.0, "d_amp": 0.0})
    with FMUPlant(fmu_dir["rigid_body_fmi2"], U3, W, options=options) as plant:
        assert plant.drift(None) is None
        plant.reset([0.3, 1.0, -0.5])
        for k in range(10):
            plant.step(k * 1e-3, 1e-3, np.zeros(3))
        assert plant.fmi_version == "2.0" and plant.kind == "cs" and plant.model_identifier == "rigid_body_fmi2"


def test_misuse_raises_runtime_error(fmu_dir):
    plant = four_state(fmu_dir)
    with pytest.raises(RuntimeError, match="before reset"):
        plant.step(0.0, 1e-3, np.zeros(4))
    with pytest.raises(RuntimeError, match="drift"):
        plant.drift(None)
    plant.close()
    with pytest.raises(RuntimeError, match="after close"):
        plant.reset()


@pytest.mark.parametrize("name, kind", [("four_state_fmi2", "cs"), ("four_state_fmi3", "me")])
def test_fmu_state_round_trip(fmu_dir, name, kind):
    with four_state(fmu_dir, name, kind) as plant:
        assert plant.can_get_set_state
        plant.reset(X0)
        for k in range(50):
            plant.step(k * 1e-3, 1e-3, np.ones(4))
        snap = plant.get_state()
        first = [plant.step(k * 1e-3, 1e-3, np.ones(4)).copy() for k in range(50, 80)]
        plant.set_state(snap)
        again = [plant.step(k * 1e-3, 1e-3, np.ones(4)).copy() for k in range(50, 80)]
        plant.free_state(snap)
        assert np.array_equal(first, again)


def test_fmu_state_needs_the_capability(fmu_dir, tmp_path):
    path = rewrite(fmu_dir["four_state_fmi2"], tmp_path / "nostate.fmu",
                   edit=lambda xml: xml.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"'))
    with FMUPlant(path, U, X) as plant:
        assert not plant.can_get_set_state
        plant.reset()
        with pytest.raises(ConfigError, match="does not support get/set FMU state.*canGetAndSetFMUstate"):
            plant.get_state()




# ---------------------------------------------------------------- resources and info

def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs /proc")
def test_create_run_close_cycles_do_not_leak(fmu_dir, tmp_root):
    u = np.zeros(4)
    for i in range(200):
        plant = FMUPlant(fmu_dir["four_state_fmi2"], U, X, F)
        plant.reset(X0)
        for k in range(100):
            plant.step(k * 1e-3, 1e-3, u)
        plant.close()
        if i + 1 == 50:
            after_50 = rss_bytes()
    growth = (rss_bytes() - after_50) / after_50
    assert growth < 0.05, f"resident memory grew {growth:.1%} from cycle 50 to 200"
    assert list(tmp_root.iterdir()) == []


def test_fmu_info(fmu_dir):
    info = fmu_info(fmu_dir["four_state_fmi3"])
    assert info["fmi_version"] == "3.0" and info["co_simulation"] and info["model_exchange"]
    assert info["model_identifiers"] == {"CoSimulation": "four_state_fmi3", "ModelExchange": "four_state_fmi3"}
    assert info["binary_for_this_platform"] and info["platforms"] == [info["this_platform"]]
    assert info["capabilities"]["CoSimulation"]["canGetAndSetFMUState"] is True
    assert info["continuous_states"] == list(X)
    by_name = {v["name"]: v for v in info["variables"]}
    assert by_name["u1"]["causality"] == "input" and by_name["d_freq"]["unit"] == "rad/s"
    faulty_info = fmu_info(fmu_dir["faulty_fmi2"])
    assert faulty_info["co_simulation"] and not faulty_info["model_exchange"]
    assert faulty_info["capabilities"]["CoSimulation"]["canHandleVariableCommunicationStepSize"] is True
    text = format_fmu_info(info)
    assert "FMI 3.0" in text and "canGetAndSetFMUState" in text
    assert re.search(r"^fault_mode\s+53\s+Integer\s+parameter\s+fixed\s+0", format_fmu_info(faulty_info), re.M)


def test_fmu_info_bad_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        fmu_info(tmp_path / "missing.fmu")
