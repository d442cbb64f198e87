"""scenarios/arm.toml and [plant] kind = "arm": loading, bad input, the rivals as the composition root builds
them, and the arm FMU in a position loop equal to the built-in arm."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.run.build import setup
from cosim.run.runner import execute
from plants.arm_model import arm_params, mass_matrix, nominal_terms

ARM = Path(__file__).resolve().parents[1] / "scenarios" / "arm.toml"


def arm_data() -> dict:
    return tomllib.loads(ARM.read_text())


def test_the_scenario_loads_as_a_second_order_arm_with_the_payload():
    s = sc.load(ARM)
    p = s.plant
    assert (p.kind, p.order, p.n, p.n_u, p.n_q) == ("arm", 2, 4, 2, 2)
    assert p.arm.payload == 1.3 and p.arm.nominal().payload == 1.0
    assert s.controller.lbkan.widths == (4, 6, 4, 2)
    # B = M̂(q_home)⁻¹ of the nominal arm at q_home = 0, as the file says (7 significant digits)
    m = np.empty((2, 2))
    mass_matrix.py_func(arm_params(**dict(zip(p.arm.names(), p.arm.nominal().params()))), np.zeros(2), m)
    np.testing.assert_allclose(np.array(p.input_matrix), np.linalg.inv(m), rtol=1e-7)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["plant"].update(order=1), "s.toml: plant.order: the arm is second order (order = 2, or leave it "
                                           "out), got order = 1"),
    (lambda d: d["plant"]["arm"].update(m2=0.0), "s.toml: plant.arm.m2: expected a number > 0, got 0.0"),
    (lambda d: d["controller"]["computed_torque"].update(bandwidth=[1.0, 2.0, 3.0]),
     "s.toml: controller.computed_torque.bandwidth: expected 1 or 2 values (one per joint), got 3"),
    (lambda d: d["controller"]["pd_ff"].update(kp=[4.0]), "s.toml: controller.pd_ff.kd: give both kp and kd"),
    (lambda d: d.update(plant={"kind": "four_state", "arm": {"payload": 2.0}}),
     "s.toml: plant.arm: applies to kind = \"arm\" (the arm) or \"fmu\""),
    (lambda d: d.update(plant={"kind": "four_state"}, controller={"kind": "computed_torque"}),
     "s.toml: controller.kind: computed_torque controls a second-order plant"),
])
def test_bad_input_is_one_line(edit, message):
    data = copy.deepcopy(arm_data())
    edit(data)
    with pytest.raises(ConfigError, match=re.escape(message)) as info:
        sc.from_dict(data, source="s.toml")
    assert "\n" not in str(info.value)


def test_computed_torque_through_the_input_map_applies_the_law():
    """The builder hands the controller (B M̂, B ĥ): τ = B⁻¹ v is the law's M̂(q) a + ĥ, payload unknown."""
    s = sc.load(ARM)
    run = setup(s, 3, "computed_torque")
    try:
        ctrl = run.controller
        ctrl.reset()
        x = np.array([0.3, -0.2, 0.5, -1.0])
        xd, xd_dot = np.array([0.1, 0.1, 0.0, 0.4]), np.array([0.0, 0.4, 2.0, -1.0])
        tau = ctrl.step(0.0, x, xd, xd_dot)
        m, h = nominal_terms(arm_params(), x)      # the nominal arm: the defaults, payload 1
        a = xd_dot[2:] - 20.0 * (x[2:] - xd[2:]) - 100.0 * (x[:2] - xd[:2])      # ω = 10, ζ = 1
        np.testing.assert_allclose(tau, m @ a + h, rtol=1e-12, atol=1e-10)
        assert run.plant.p[-1] == 1.3           # the plant's arm carries the payload
    finally:
        run.plant.close()


def fmu_arm_data(path: Path, kind: str) -> dict:
    """scenarios/arm_fmi2_cs.toml, 1 s, on the FMU ``path`` through ``kind``."""
    data = tomllib.loads(ARM.with_name("arm_fmi2_cs.toml").read_text())
    data["run"].update(duration=1.0)
    data["plant"].update(fmu=str(path), interface=kind)
    return data


@pytest.mark.parametrize("name, kind, controller", [("arm_fmi2", "cs", "computed_torque"),
                                                    ("arm_fmi3", "me", "pd_ff")])
def test_position_loop_on_the_arm_fmu_equals_the_built_in_arm(fmu_dir, name, kind, controller):
    """scenarios/arm_fmi2_cs.toml (the FMU with payload 1.3 in its start values, the nominal [plant.arm]):
    the same run as scenarios/arm.toml on the built-in arm, to 1e-12 (CS: the FMU's RK4 in C; ME: the
    master's), and the two files differ only in the plant."""
    builtin = sc.from_dict({**arm_data(), "run": {**arm_data()["run"], "duration": 1.0}}, source="arm")
    data = fmu_arm_data(fmu_dir[name], kind)
    assert {k: v for k, v in data.items() if k not in ("plant", "disturbance")} == {
        k: v for k, v in arm_data().items() if k not in ("plant", "disturbance") and k != "run"} | {"run": data["run"]}
    fmu = sc.from_dict(data, source="fmu arm")
    _, rec_b, out_b, _ = execute(builtin, 5, kind=controller)
    _, rec_f, out_f, _ = execute(fmu, 5, kind=controller)
    assert out_b.steps == out_f.steps == 1000
    xb, xf = rec_b.x[:rec_b.rows], rec_f.x[:rec_f.rows]
    assert np.max(np.abs(xf - xb) / np.maximum(1.0, np.abs(xb))) <= 1e-12
    assert np.max(np.abs(xb - xb[0])) > 0.1       # it really moved
