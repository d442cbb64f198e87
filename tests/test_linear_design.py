"""Linear baseline: LQR design, the controller and its contract, closed-loop runs."""

from __future__ import annotations

import control
import numpy as np
import pytest

from cosim.loop.master import TRUNCATED, simulate
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.reference import Sinusoid
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear import (LinearController,
    design_dlqr,
    design_dlqr_sampled,
    design_lqr,
    lqr_for_model,
    lqr_for_plant_fd,
    weight_matrix)
from lbkan_fmu.protocol import check_controller
from plants.four_state import FourStatePlant

from tests.linear_helpers import H, linearize_builtin, lqr_for_builtin, expm_step, StatefulPlant


# --- design ----------------------------------------------------------------------------------------


def test_weights_scalar_vector_matrix_agree():
    A, B, _ = linearize_builtin()
    K1 = design_lqr(A, B, 1.0, 0.01)
    K2 = design_lqr(A, B, np.ones(4), [0.01] * 4)
    K3 = design_lqr(A, B, np.eye(4), 0.01 * np.eye(4))
    np.testing.assert_allclose(K1, K2)
    np.testing.assert_allclose(K1, K3)
    np.testing.assert_allclose(K1, control.lqr(A, B, np.eye(4), 0.01 * np.eye(4))[0])
    assert np.linalg.eigvals(A - B @ K1).real.max() < 0


@pytest.mark.parametrize("Q, R, match", [
    (np.ones(3), 0.01, "Q must be .* vector of length 4 or a 4x4 matrix"),
    (np.ones((4, 3)), 0.01, "Q must be"),
    (1.0, np.ones((2, 2)), "R must be .* 4x4"),
    (1.0, 0.0, "R must be positive definite"),
    (1.0, [0.01, 0.01, -1.0, 0.01], "R must be positive definite"),
    (-1.0, 0.01, "Q must be positive semi-definite"),
    (np.triu(np.ones((4, 4))), 0.01, "Q must be symmetric"),
    (np.nan, 0.01, "Q must be"),
    ("big", 0.01, "Q must be numbers"),
    (1.0, [[0.01, 0.0], [0.0]], "R must be numbers"),
])
def test_bad_weights(Q, R, match):
    A, B, _ = linearize_builtin()
    with pytest.raises(ConfigError, match=match):
        design_lqr(A, B, Q, R)
    with pytest.raises(ConfigError, match=match):
        lqr_for_builtin(H, Q, R, design="discrete")


def test_semidefinite_q_is_accepted():
    assert weight_matrix([1.0, 0.0, 1.0, 1.0], 4, "Q", definite=False)[1, 1] == 0.0


def test_discrete_designs_agree():
    """dlqr on the zoh-sampled model, dlqr on the FD step model and lqr agree for a small step."""
    A, B, _ = linearize_builtin()
    K_c = design_lqr(A, B, 1.0, 0.01)
    K_s = design_dlqr_sampled(A, B, H, 1.0, 0.01)
    Phi, Gamma = expm_step(A, B, H)
    np.testing.assert_allclose(K_s, design_dlqr(Phi, Gamma, 1.0, 0.01), rtol=1e-8)
    np.testing.assert_allclose(K_s, K_c, rtol=0, atol=0.05 * np.abs(K_c).max())
    plant = StatefulPlant(FourStatePlant(d_amp=0.0))
    plant.reset()
    K_fd = lqr_for_plant_fd(plant, H, 1.0, 0.01).K
    np.testing.assert_allclose(K_fd, K_s, atol=0.05 * np.abs(K_s).max())
    assert np.abs(np.linalg.eigvals(Phi - Gamma @ K_s)).max() < 1


def test_bad_model_and_options():
    with pytest.raises(ConfigError, match="B must be"):
        lqr_for_model(np.eye(2), np.ones((2, 1)), H, 1.0, 1.0)
    with pytest.raises(ConfigError, match="A must be"):
        lqr_for_model(np.ones((2, 3)), np.eye(2), H, 1.0, 1.0)
    with pytest.raises(ConfigError, match="design"):
        lqr_for_builtin(H, 1.0, 0.01, design="hinf")
    with pytest.raises(ConfigError, match="feedforward"):
        lqr_for_builtin(H, 1.0, 0.01, feedforward="none")
    with pytest.raises(ConfigError, match="needs the drift Jacobian A"):
        LinearController(np.eye(2), "model")
    with pytest.raises(ConfigError, match="K must be"):
        LinearController(np.ones((2, 3)))
    with pytest.raises(ConfigError, match="stabilisable"):
        design_lqr(np.eye(2), np.zeros((2, 2)), 1.0, 1.0)


# --- the controller --------------------------------------------------------------------------------


@pytest.mark.parametrize("feedforward", ["xd_dot", "model"])
@pytest.mark.parametrize("design", ["continuous", "discrete"])
def test_controller_contract(feedforward, design):
    check_controller(lambda: lqr_for_builtin(H, 1.0, 0.01, design=design, feedforward=feedforward))


@pytest.mark.parametrize("feedforward", ["xd_dot", "model"])
def test_controller_contract_fd(feedforward):
    def make():
        plant = StatefulPlant(FourStatePlant())
        plant.reset()
        return lqr_for_plant_fd(plant, H, 1.0, 0.01, feedforward=feedforward)

    check_controller(make)


def test_control_law_values():
    rng = np.random.default_rng(2)
    x_op = rng.normal(size=4)
    A, _, f_op = linearize_builtin(x_op)
    x, xd, xd_dot = rng.normal(size=(3, 4))
    for ff in ("xd_dot", "model"):
        ctrl = lqr_for_builtin(H, [1.0, 2.0, 3.0, 4.0], 0.01, feedforward=ff, x_op=x_op)
        K = ctrl.K
        ctrl.reset()
        assert ctrl.phi_hat is None
        u = ctrl.step(0.0, x, xd, xd_dot)
        if ff == "xd_dot":
            np.testing.assert_allclose(u, xd_dot - K @ (x - xd), rtol=1e-13)
            np.testing.assert_array_equal(ctrl.phi_hat, np.zeros(4))
        else:
            # rtol: the feedforward goes through pinv(B), B = I only to control.linearize's rounding.
            np.testing.assert_allclose(u, xd_dot - (f_op + A @ (xd - x_op)) - K @ (x - xd), rtol=1e-7)
            np.testing.assert_allclose(ctrl.phi_hat, f_op + A @ (x - x_op), rtol=1e-12)
        assert ctrl.step(H, x, xd, xd_dot) is u          # preallocated output buffer
    assert ctrl.get_params().shape == (0,)
    ctrl.set_params(np.zeros(0))
    with pytest.raises(ValueError):
        ctrl.set_params(np.zeros(1))
    with pytest.raises(ValueError):
        ctrl.reset(np.zeros(3))


def test_model_feedforward_with_input_matrix():
    """With B ≠ I the feedforward goes through B⁺: the linear model then follows xd exactly."""
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[2.0, 0.0], [1.0, 1.0]])
    ctrl = lqr_for_model(A, B, H, 1.0, 1.0, feedforward="model")
    ctrl.reset()
    xd, xd_dot = np.array([0.3, -0.2]), np.array([1.0, 0.5])
    u = ctrl.step(0.0, xd, xd, xd_dot)                  # e = 0: pure feedforward
    np.testing.assert_allclose(A @ xd + B @ u, xd_dot, atol=1e-12)


# --- closed loop on the paper plant ----------------------------------------------------------------


def paper_run(ctrl, T=100.0, seed=0):
    rng = np.random.default_rng(seed)
    a, b, c = rng.uniform(0.5, 1.5), rng.uniform(0.2, 0.5), rng.uniform(0.0, np.pi)
    ref = Sinusoid(np.full(4, a), np.full(4, b), np.full(4, c))
    x0 = np.random.default_rng(seed).uniform(-8, 8, 4)
    plant = FourStatePlant()
    n = int(round(T / H))
    rec = Recorder(RecordingPlan(n, 100, 4, H, 10.0), drift=plant.drift)
    outcome = simulate(plant, ctrl, ref, 0.0, H, n, [rec], x0=x0)
    return outcome, rec.metrics()


def test_lqr_paper_run():
    outcome, m = paper_run(lqr_for_builtin(H, 1.0, 0.01))
    assert outcome.status == TRUNCATED and outcome.steps == 100_000
    # Measured 0.589 (steady part, t ≥ 10 s: 0.514); the adaptive controllers reach ≈ 0.2.
    assert 0.3 <= m["rms_e"] <= 0.9, m
    assert 0.3 <= m["rms_e_ss"] <= 0.9, m


@pytest.mark.parametrize("feedforward", ["xd_dot", "model"])
def test_lqr_fd_discrete_run_matches_builtin(feedforward):
    """The FD step model (Euler-equivalent feedforward) behaves like the control.linearize model."""
    plant = StatefulPlant(FourStatePlant())
    plant.reset()
    _, m_fd = paper_run(lqr_for_plant_fd(plant, H, 1.0, 0.01, feedforward=feedforward), T=20.0)
    _, m_c = paper_run(lqr_for_builtin(H, 1.0, 0.01, design="discrete", feedforward=feedforward), T=20.0)
    assert abs(m_fd["rms_e"] - m_c["rms_e"]) < 0.02 * m_c["rms_e"]
