"""Issue 27: ``[disturbance]`` on a second-order FMU plant acts on q̈ with τ — one channel per input.

``q̈ = f(q, q̇) + B τ + d`` (SPEC §5.2): d has n channels (the inputs), not the 2n states ``[q; q̇]``;
on an FMU it enters after the map and the limits, ``u_fmu = clip(B⁻¹ v + o) + B⁻¹ d(t_k)``.  Checked
on the arm FMU (FMI 2.0 CS, which equals the built-in arm to 1e-12): with the inputs held at 0 the
FMU run is the built-in arm driven open loop by ``B⁻¹ d(t_k)``; the compiled FMU loop equals the
generic one; a list of 2n values is refused in one line naming the key.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.config.schema import FieldError
from cosim.run.runner import execute
from lbkan_fmu.errors import ConfigError
from plants.arm import ArmPlant
from plants.arm_model import arm_params

SCEN = Path(__file__).resolve().parents[1] / "scenarios" / "arm_fmi2_cs.toml"
AMP, FREQ = [0.4, -0.3], [2.0, 3.0]


def data(fmu: Path, **disturbance) -> dict:
    d = tomllib.loads(SCEN.read_text(encoding="utf-8"))
    d["run"].update(duration=0.5, steady_from=0.1, record_every=5, snapshot_every=0.1)
    d["plant"].update(fmu=str(fmu), x0=[0.2, -0.1, 0.0, 0.3])
    d["disturbance"] = {"kind": "sinusoid", "amplitude": AMP, "frequency": FREQ, **disturbance}
    return d


def test_the_disturbance_has_one_channel_per_input_and_a_wrong_length_is_one_line(fmu_dir):
    with pytest.raises((ConfigError, FieldError)) as err:
        sc.from_dict(data(fmu_dir["arm_fmi2"], amplitude=[0.1, 0.2, 0.3, 0.4]), source="arm.toml")
    msg = str(err.value)
    assert "\n" not in msg and "disturbance.amplitude" in msg
    assert "expected 1 or 2 values (one per input: d acts on q̈ with τ for order = 2), got 4" in msg
    sc.from_dict(data(fmu_dir["arm_fmi2"]), source="arm.toml")        # 2 values: one per input


def test_held_inputs_make_the_fmu_the_built_in_arm_driven_by_binv_d(fmu_dir):
    d = data(fmu_dir["arm_fmi2"])
    d["controller"].update(kind="none", u_const=[0.0, 0.0])
    scen = sc.from_dict(d, source="arm.toml")
    summary, rec, out, _ = execute(scen, 0)
    assert out.status == "truncated" and out.steps == 500
    t = rec.t[:rec.rows]
    dist = np.column_stack([a * np.sin(w * t) for a, w in zip(AMP, FREQ)])
    assert rec.d.shape == (rec.rows, 2) and np.allclose(rec.d[:rec.rows], dist, rtol=0, atol=1e-15)
    assert np.array_equal(rec.u[:rec.rows], np.zeros((rec.rows, 2)))        # the recorded u is without d
    binv = np.linalg.inv(np.array(scen.plant.input_matrix))
    arm = ArmPlant(arm_params(payload=1.3), d_amp=0.0)
    x = arm.reset(np.array([0.2, -0.1, 0.0, 0.3]))
    h, xs = scen.run.step, [x.copy()]
    for k in range(out.steps - 1):
        dk = np.array([a * np.sin(w * (k * h)) for a, w in zip(AMP, FREQ)])
        xs.append(arm.step(k * h, h, binv @ dk).copy())
    ref = np.array(xs)[::scen.run.record_every]
    got = rec.x[:rec.rows]
    assert np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))) <= 1e-12
    assert np.max(np.abs(ref - ref[0])) > 1e-2          # d moved the arm


def test_the_compiled_fmu_loop_equals_the_generic_one_with_the_disturbance(fmu_dir):
    scen = sc.from_dict(data(fmu_dir["arm_fmi2"]), source="arm.toml")
    fast, rec_f, _, _ = execute(scen, 2)
    slow, rec_g, _, _ = execute(scen, 2, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fmu-compiled", "generic"), fast["loop_reason"]
    a, b = rec_f.arrays(), rec_g.arrays()
    assert a["d"].shape[1] == 2
    for key in ("x", "u", "d", "e", "r", "phi_hat"):
        assert np.array_equal(a[key], b[key]), key
    assert fast["rms_e"] == slow["rms_e"]
