"""Input and state maps, actuator limits and the freeze rule (issue 9: [plant] input_matrix, input_scale,
state_scale, u_min / u_max, adapt_saturated).

The freeze rule is checked against the plain step: the update of a step whose
channel ``i`` is clipped equals, bit for bit, the unlimited step's update at
the same state with ``e_i = 0`` (``xd_i = x_i``: the update sees ``e`` only).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from lbkan_fmu.actuation import Actuation
from lbkan_fmu.actuation_kernels import ActuatedController
from lbkan_fmu.controller import LawGains, LyapunovController
from tests.scenario_text import paper_fmu

ROOT = Path(__file__).resolve().parents[1]
N = 3


def network(kind: str):
    if kind == "lbkan":
        from lbkan_fmu.networks.kan import KAN
        return KAN((N, 4, N))
    if kind == "lbdnn":
        from lbkan_fmu.networks.dnn import DNN
        return DNN((N, 6, N))
    from lbkan_fmu.networks.lstm import LSTM
    return LSTM(N, 4)


def controller(kind: str, act=None):
    net = network(kind)
    theta = net.init_params(np.random.default_rng(1), -0.5, 0.5)
    c = LyapunovController(net, 1e-3, theta, LawGains(gamma=50.0), kind)
    return c if act is None else ActuatedController(c, act)


X = np.array([2.0, 0.1, -0.4])
XD, XDD = np.zeros(N), np.array([0.0, 0.3, 0.0])


def two_steps(c, xd=XD):
    """Two steps (the second sees the recurrent state of the first); θ̂ after each."""
    c.reset()
    out = []
    for k in range(2):
        c.step(k * 1e-3, X + 0.01 * k, xd, XDD)
        out.append(c.get_params())
    return out


@pytest.mark.parametrize("kind", ["lbkan", "lbdnn", "lblstm"])
def test_freeze_zeroes_the_clipped_channels_error_in_the_update(kind):
    # Channel 1 (e = 2, v ≈ -22) is clipped at -1; the others are inside ±100.
    act = Actuation(N, u_min=(-1.0, -100.0, -100.0), u_max=(100.0,))
    limited = controller(kind, act)
    got = two_steps(limited)
    assert limited.clipped.tolist() == [True, False, False] and limited.counts.tolist() == [2, 0, 0, 2]
    assert limited.u[0] == -1.0 and limited.v[0] < -1.0
    # The plain step with e_1 = 0: xd_1 = x_1 at each step.
    plain = controller(kind)
    plain.reset()
    want = []
    for k in range(2):
        x = X + 0.01 * k
        xd = XD.copy()
        xd[0] = x[0]
        plain.step(k * 1e-3, x, xd, XDD)
        want.append(plain.get_params())
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    # ... and it differs from the unclipped update (the rule does something).
    assert not np.array_equal(got[0], two_steps(controller(kind))[0])


@pytest.mark.parametrize("kind", ["lbkan", "lblstm"])
def test_full_input_matrix_pauses_the_update_while_any_channel_is_clipped(kind):
    B = np.array([[2.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.5, 0.0, 1.5]])
    act = Actuation(N, input_matrix=tuple(map(tuple, B)), u_min=(-5.0,), u_max=(5.0,))
    c = controller(kind, act)
    c.reset()
    theta0 = c.get_params()
    u = c.step(0.0, X, XD, XDD)
    assert c.clipped.any()
    assert np.array_equal(c.get_params(), theta0)              # paused
    assert np.allclose(u, np.clip(np.linalg.solve(B, c.v), -5.0, 5.0), rtol=0, atol=1e-12)
    if kind == "lblstm":       # the recurrent state still advances: the next v equals the plain controller's
        plain = controller(kind)
        plain.reset()
        plain.step(0.0, X, XD, XDD)
        plain.set_params(theta0)
        assert np.array_equal(c.inner.step(1e-3, X, XD, XDD), plain.step(1e-3, X, XD, XDD))


def test_continue_adapts_as_if_unclipped_and_no_limits_change_nothing():
    act = Actuation(N, u_min=(-1.0,), u_max=(1.0,), adapt_saturated="continue")
    assert all(np.array_equal(a, b) for a, b in zip(two_steps(controller("lbkan", act)), two_steps(controller("lbkan"))))
    wide = controller("lbkan", Actuation(N, u_min=(-1e6,), u_max=(1e6,)))
    plain = controller("lbkan")
    assert all(np.array_equal(a, b) for a, b in zip(two_steps(wide), two_steps(plain)))
    assert np.array_equal(wide.u, wide.v) and not wide.clipped.any()


def test_diagonal_map_for_the_lqr_and_constant_controllers():
    from lbkan_fmu.constant import ConstantInput

    act = Actuation(2, input_scale=(-50.0, 2.0), input_offset=(1.0, 0.0), u_min=(-60.0,), u_max=(60.0,))
    c = ActuatedController(ConstantInput(2, [0.5, 40.0]), act)
    c.reset()
    u = c.step(0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    assert u.tolist() == [-50.0 * 0.5 + 1.0, 60.0] and c.clipped.tolist() == [False, True]
    assert c.clipped_summary() == {"clipped_samples": 1, "clipped_per_input": [0, 1]}


def builtin(**plant):
    return sc.Scenario().replace(run__duration=20.0, **{f"plant__{k}": v for k, v in plant.items()})


def test_limits_bind_on_the_builtin_plant_u_stays_inside_and_the_run_stays_bounded():
    lo, hi = (-9.0, -7.0, -8.0, -9.0), (9.0, 6.0, 8.0, 9.0)
    summary, rec, out, _ = execute(builtin(u_min=lo, u_max=hi), 0)
    ts = {**rec.arrays(), **{k: c.arrays()[k] for c in rec.companions for k in c.arrays()}}
    assert out.status == "truncated" and summary["loop"] == "generic" and "actuator limits" in summary["loop_reason"]
    u, v, clipped = ts["u"], ts["v"], ts["clipped"]
    assert np.all(u >= np.array(lo)) and np.all(u <= np.array(hi))
    assert summary["clipped_samples"] > 0 and clipped.any()
    assert np.array_equal(u[~clipped], v[~clipped]) and np.all((v[clipped] < np.broadcast_to(lo, v.shape)[clipped])
                                                                | (v[clipped] > np.broadcast_to(hi, v.shape)[clipped]))
    assert np.abs(ts["x"]).max() < 20 and summary["rms_e_ss"] < 0.5        # bounded, and tracking after the start
    assert summary["theta_norm_max"] <= 5.0 + 1e-12


def test_no_limits_keep_the_fused_loop_and_its_numbers():
    base, rec_b, _, _ = execute(builtin(), 0)
    wide, rec_w, _, _ = execute(builtin(u_min=(-1e12,), u_max=(1e12,)), 0)
    assert base["loop"] == "fused" and wide["loop"] == "generic"
    assert np.array_equal(rec_b.arrays()["x"], rec_w.arrays()["x"])       # the generic loop gives the same numbers
    assert wide["clipped_samples"] == 0


def fmu_scenario(tmp_path, fmu, extra="", kind="lbkan", duration=2.0, tail="", name="s.toml"):
    path = tmp_path / name
    path.write_text(paper_fmu(fmu, duration, interface=None, record_every=1)
                    + f'{extra}\n[controller]\nkind = "{kind}"\n{tail}\n')
    return path


def test_state_map_measures_x_applies_x0_and_scales_the_drift(fmu_dir, tmp_path):
    from plants.four_state import drift

    S, o = np.array([-2.0, 0.5, 1.0, 4.0]), np.array([1.0, 0.0, -3.0, 0.25])
    # ẋ = S ẏ = S f(y) + S u: input_scale = 1/S makes it x' = f_x(x) + v, the controller's form.
    extra = (f"state_scale = {S.tolist()}\nstate_offset = {o.tolist()}\ninput_scale = {(1 / S).tolist()}\n"
             f"x0 = [1.0, 2.0, -1.0, 0.5]")
    scen = sc.load(fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], extra))
    summary, rec, out, _ = execute(scen, 0)
    x, f = rec.arrays()["x"], rec.arrays()["f"]
    assert out.status == "truncated", out.message
    assert np.abs(x[0] - [1.0, 2.0, -1.0, 0.5]).max() <= 1e-15 and np.abs(rec.arrays()["e"][-1]).max() < 0.5
    y = (x - o) / S
    want = np.array([S * drift_of(drift, yk) for yk in y])
    assert np.abs(f - want).max() <= 1e-12 * (1 + np.abs(want).max())


def drift_of(drift, y):
    f = np.empty(4)
    drift(np.ascontiguousarray(y), f)
    return f


def test_lqr_goes_through_the_same_map(fmu_dir, tmp_path):
    model = '[controller.lqr]\nfeedforward = "model"'
    plain = sc.load(fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], kind="lqr", tail=model))
    mapped = sc.load(fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], "input_offset = [0.5, -0.5, 0.0, 0.25]",
                                  kind="lqr", tail=model, name="m.toml"))
    a, rec_a, _, _ = execute(plain, 0)
    b, rec_b, _, _ = execute(mapped, 0)
    v = rec_b.companions[0].arrays()["v"]
    assert np.array_equal(rec_b.arrays()["u"], v + np.array([0.5, -0.5, 0.0, 0.25]))
    # Linearised on the plant as seen in v, the model holds the offset in its f_op and the
    # feedforward cancels it: the same closed loop, but for the one-step model's O(h) bias.
    assert np.abs(rec_a.arrays()["x"] - rec_b.arrays()["x"]).max() < 2e-3     # O(h) bias of the one-step model
    assert b["rms_e"] == pytest.approx(a["rms_e"], rel=1e-3)


def cli(*args, tmp):
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env,
                          cwd=ROOT)


@pytest.mark.parametrize("extra,key,fragment", [
    ("input_matrix = [[1.0, 2.0, 0.0, 0.0], [2.0, 4.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]",
     "plant.input_matrix", "singular"),
    ("input_matrix = [[1.0, 0.0], [0.0, 1.0]]", "plant.input_matrix", "expected 4x4"),
    ("input_scale = [1.0, 2.0]", "plant.input_scale", "expected 1 or 4 values"),
    ("input_scale = [1.0, 0.0, 1.0, 1.0]", "plant.input_scale", "non-zero"),
    ("state_offset = [1.0, 2.0, 3.0]", "plant.state_offset", "expected 1 or 4 values"),
    ("u_min = [1.0]\nu_max = [0.0]", "plant.u_min", "below u_max"),
    ("u_max = [1.0, 2.0, 3.0]", "plant.u_max", "expected 1 or 4 values"),
    ("adapt_saturated = \"stop\"", "plant.adapt_saturated", "\"freeze\" or \"continue\""),
    ("input_matrix = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n"
     "input_scale = [2.0]", "plant.input_scale", "not both"),
])
def test_bad_maps_are_one_line_errors_naming_the_key(fmu_dir, tmp_path, extra, key, fragment):
    path = fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], extra)
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and fragment in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_limits_through_the_cli_write_v_u_and_the_clipped_counts(fmu_dir, tmp_path):
    path = fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], "u_min = [-9.0]\nu_max = [9.0]")
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    ts = np.load(tmp_path / "o" / "timeseries.npz")
    assert {"u", "v", "clipped"} <= set(ts.files) and ts["clipped"].dtype == bool
    assert np.abs(ts["u"]).max() <= 9.0 and np.abs(ts["v"]).max() > 9.0
    assert summary["clipped_samples"] == int(ts["clipped"].any(axis=1).sum()) > 0      # record_every = 1
