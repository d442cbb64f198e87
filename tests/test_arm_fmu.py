"""The arm FMUs (fmus/src/arm) equal the built-in arm (plants/arm.py): CS to 1e-12, ME through the same RK4."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.models import MODELS
from lbkan_fmu.errors import RunError
from plants import Plant, check_plant
from plants.arm import ArmPlant
from plants.arm_model import DEFAULTS, PARAM_NAMES, arm_params
from plants.fmu.plant import FMUPlant, FMUPlantOptions

from tests.fmu_plant_helpers import open_loop_worst, solver_options

Q, TAU, F = ("q1", "q2", "dq1", "dq2"), ("tau1", "tau2"), ("f1", "f2", "f3", "f4")
X0 = np.array([0.4, -0.7, 0.3, -0.2])
#: A heavier second link (the scenario's unknown payload), other numbers off their defaults too.
TRUE = {"payload": 1.3, "m1": 1.2, "fv2": 0.25, "g": 9.8}


def arm_fmu(fmu_dir, name, kind, **kw) -> FMUPlant:
    return FMUPlant(fmu_dir[name], TAU, Q, F, options=FMUPlantOptions(kind=kind, **kw))


def test_parameters_follow_the_built_in_arms_array():
    """The FMUs' parameters after d_amp, d_freq are plants/arm_model.py's array, in its order, and no
    value reference is shared (13 Real parameters: the Integer ones move to 61, 62)."""
    for name in ("arm_fmi2", "arm_fmi3"):
        spec = MODELS[name]
        assert tuple(p.name for p in spec.real_params()[2:]) == PARAM_NAMES
        assert tuple(p.start for p in spec.real_params()[2:]) == DEFAULTS
        vrs = {v.name: v.vr for v in spec.variables()}
        assert len(vrs) == len(set(vrs.values())), "value references collide"
        assert (vrs["payload"], vrs["integrator"], vrs["n_substeps"]) == (53, 61, 62)
    assert {v.name: v.vr for v in MODELS["four_state_fmi2"].variables()}["integrator"] == 51


@pytest.mark.parametrize("name, kind", [("arm_fmi2", "cs"), ("arm_fmi3", "me"), ("arm_fmi3", "cs")])
def test_meets_the_plant_contract(fmu_dir, name, kind):
    plant = arm_fmu(fmu_dir, name, kind)
    assert isinstance(plant, Plant)
    assert (plant.input_names, plant.output_names) == (TAU, Q)
    check_plant(plant)


@pytest.mark.parametrize("name, kind, integrator, n_sub", [
    ("arm_fmi2", "cs", "rk4", 1), ("arm_fmi3", "cs", "rk4", 1),
    ("arm_fmi2", "me", "rk4", 1), ("arm_fmi3", "me", "rk4", 1),
    ("arm_fmi2", "cs", "euler", 1), ("arm_fmi3", "me", "rk4", 3), ("arm_fmi2", "cs", "rk4", 4),
])
def test_open_loop_matches_builtin_arm(fmu_dir, name, kind, integrator, n_sub):
    """Random torques for 5 s with a payload and a disturbance: every output within 1e-12 relative."""
    h, n_steps = 1e-3, 5_000
    d = {"d_amp": 0.3, "d_freq": 1.7}
    ref = ArmPlant(arm_params(**TRUE), integrator=integrator, n_substeps=n_sub, **d)
    us = np.random.default_rng(3).uniform(-4, 4, size=(n_steps, 2))
    with arm_fmu(fmu_dir, name, kind, **solver_options(kind, integrator, n_sub, {**TRUE, **d})) as plant:
        worst, y, r = open_loop_worst(plant, ref, us, X0, h, relative=True)
        assert worst <= 1e-12
        np.testing.assert_allclose(plant.drift(y), ref.drift(r), rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(y - X0)) > 0.5       # it really moved (the arm falls under gravity)


def test_fmu_refuses_a_massless_link(fmu_dir):
    with pytest.raises(RunError, match="Arm parameter m2 = 0 must be > 0"):
        with arm_fmu(fmu_dir, "arm_fmi2", "cs", start_values={"m2": 0.0}) as plant:
            plant.reset(X0)
