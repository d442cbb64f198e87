"""The controller contract and the closed loop's known answers."""

import numpy as np
import pytest

from cosim.loop.master import TRUNCATED, simulate
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.reference import Sinusoid
from lbkan_fmu import KAN, LbKANController, check_controller
from lbkan_fmu.controller import LawGains
from lbkan_fmu.controller import LbDNNController
from lbkan_fmu.networks.dnn import DNN
from lbkan_fmu.controller import LbLSTMController
from lbkan_fmu.networks.lstm import LSTM
from lbkan_fmu.errors import ConfigError
from plants import FourStatePlant
from tests.mocks import ConstantController, OracleController, TrajectoryObserver


def make_kan_controller():
    kan = KAN((4, 6, 4, 4))
    return LbKANController(kan, 1e-3, kan.init_params(np.random.default_rng(0)))


@pytest.mark.parametrize("make", [make_kan_controller, lambda: ConstantController(4)],
                         ids=["lbkan", "mock-constant"])
def test_conformance(make):
    check_controller(make)


def test_error_decays_at_rate_k_e_when_phi_hat_is_the_true_drift():
    """With Φ̂ = f, k_s = 0 and d = 0 the analysis gives ė = −k_e e: e(t) = e(0) exp(−k_e t)."""
    h, k_e = 1e-4, 11.0
    plant = FourStatePlant(d_amp=0.0)
    ctrl = OracleController(plant, k_e=k_e)
    ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.3), np.full(4, 0.5))
    obs = TrajectoryObserver()
    x0 = np.array([3.0, -2.0, 1.0, 4.0])
    simulate(plant, ctrl, ref, 0.0, h, 5000, [obs], x0=x0)
    t = np.array(obs.t)
    e = np.array(obs.x) - np.array([ref(tk)[0].copy() for tk in t])
    predicted = (x0 - ref(0.0)[0]) * np.exp(-k_e * t)[:, None]
    # Zero-order hold adds an O(k_e² h t) relative error: 11² · 1e-4 · 0.5 / 2 ≈ 0.3 %.
    assert np.abs(e - predicted).max() < 5e-3 * np.abs(x0 - ref(0.0)[0]).max()
    slope = np.polyfit(t, np.log(np.linalg.norm(e, axis=1)), 1)[0]
    assert slope == pytest.approx(-k_e, rel=5e-3)


def test_theta_checkpoint_and_warm_start():
    ctrl = make_kan_controller()
    ctrl.reset()
    x = np.array([1.0, -1.0, 0.5, 2.0])
    for _ in range(50):
        ctrl.step(0.0, x, np.zeros(4), np.zeros(4))
    saved = ctrl.get_params()
    u_next = ctrl.step(0.0, x, np.zeros(4), np.zeros(4)).copy()
    warm = make_kan_controller()
    warm.reset(saved)                      # warm start from the checkpoint
    assert np.array_equal(warm.step(0.0, x, np.zeros(4), np.zeros(4)), u_next)


def test_bad_construction():
    kan = KAN((4, 6, 3))
    with pytest.raises(ConfigError, match="width"):
        LbKANController(kan, 1e-3, np.zeros(kan.num_params))
    kan = KAN((4, 4))
    with pytest.raises(ConfigError, match="shape"):
        LbKANController(kan, 1e-3, np.zeros(3))
    with pytest.raises(ConfigError, match="dt"):
        LbKANController(kan, 0.0, np.zeros(kan.num_params))
    with pytest.raises(ConfigError, match="gamma"):
        LawGains(gamma=-1.0)


@pytest.mark.parametrize("make", [lambda rng, h: LbKANController(KAN((4, 6, 4, 4)), h, KAN((4, 6, 4, 4)).init_params(rng)),
                                  lambda rng, h: LbDNNController(DNN(), h, DNN().init_params(rng)),
                                  lambda rng, h: LbLSTMController(LSTM(), h, LSTM().init_params(rng))],
                         ids=["lbkan", "lbdnn", "lblstm"])
def test_closed_loop_smoke(make):
    h, n_steps = 1e-3, 10_000
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-8, 8, 4)
    ctrl = make(rng, h)
    plant = FourStatePlant()
    ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.35), np.full(4, np.pi / 4))
    rec = Recorder(RecordingPlan(n_steps, 10, 4, h, steady_from=2.0), drift=plant.drift)
    outcome = simulate(plant, ctrl, ref, 0.0, h, n_steps, [rec], x0=x0)
    assert outcome.status == TRUNCATED and outcome.steps == n_steps
    m = rec.metrics()
    # rms_e over 10 s is dominated by the transient from x(0) (≈ ‖e(0)‖² / (2 k_e T), SPEC §6):
    # ≈ 0.8 for this draw, so the 0.5 level is asked of the tracking after it.
    e0 = x0 - ref(0.0)[0]
    assert m["rms_e"] < np.sqrt(e0 @ e0 / (2 * ctrl.gains.k_e * n_steps * h) + 0.5**2)
    assert m["rms_e_ss"] < 0.5
    assert m["theta_norm_max"] <= ctrl.gains.theta_bar + 1e-12
