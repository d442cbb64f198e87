"""Linear baseline (SPEC §5): linearisation, finite-difference step model, LQR design, controller, closed loop."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from cosim.loop.master import TRUNCATED, simulate
from cosim.loop.observers import Recorder
from cosim.loop.reference import Sinusoid
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear import (LinearController, design_dlqr, design_dlqr_sampled, design_lqr, euler_equivalent,
                              linearize_discrete_fd, linearize_nonlinear, lqr_for_drift, lqr_for_model, lqr_for_plant,
                              lqr_for_plant_fd, weight_matrix)
from lbkan_fmu.protocol import check_controller
from plants.four_state import FourStatePlant

H = 1e-3
X_NAMES, U_NAMES = ("x1", "x2", "x3", "x4"), ("u1", "u2", "u3", "u4")


def jacobian(x):
    """The analytic Jacobian of the paper drift f (SPEC §2), written out independently."""
    x1, x2, x3, x4 = x
    pi = np.pi
    s2 = 1.0 / np.cosh(x1 + np.sin(pi * x2)) ** 2
    E = np.exp(-(x2 ** 2 + x3 ** 2))
    c14, s23 = np.cos(pi * (x1 + x4)), np.sin(pi * (x3 + x2))
    sg = 1.0 / (1.0 + np.exp(-(x1 - x2)))
    return np.array([
        [4 * s2, 4 * s2 * pi * np.cos(pi * x2), 0.0, 0.0],
        [0.0, -10 * x2 * E, -10 * x3 * E, 0.0],
        [3 * pi * c14, -2 * pi * s23, -2 * pi * s23, 3 * pi * c14],
        [4 * sg * (1 - sg), -4 * sg * (1 - sg), 0.0, 2 * np.cos(2 * x4)],
    ])


def builtin_drift(x):
    """The paper plant's drift f(x), shape (4,), as the built-in plant gives it."""
    return FourStatePlant().drift(x)


def linearize_builtin(x_op=None, u_op=None):
    return linearize_nonlinear(builtin_drift, 4, x_op, u_op)


def lqr_for_builtin(dt, Q, R, design="continuous", feedforward="xd_dot", x_op=None):
    """The LQR of the built-in plant, from the model it provides (its drift function)."""
    return lqr_for_plant(FourStatePlant(), dt, Q, R, design, feedforward, x_op)


def expm_step(A, B, h):
    """``(Φ, Γ)`` of the zero-order-hold discretisation: blocks of expm([[A, B], [0, 0]] h)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * h)
    return E[:n, :n], E[:n, n:]


class StatefulPlant:
    """A plant offering the FMU get/set-state capability; tokens are copies of the state.

    Wraps ``inner`` (a plant with ``_x`` as its whole state).  Live tokens are
    tracked so that tests can check every saved state is freed.
    """

    can_get_set_state = True
    name = "mock"

    def __init__(self, inner):
        self.inner = inner
        self.input_names, self.output_names = inner.input_names, inner.output_names
        self.live_tokens = set()

    def reset(self, x0=None):
        return self.inner.reset(x0)

    def step(self, t, h, u):
        return self.inner.step(t, h, u)

    def drift(self, y):
        return self.inner.drift(y)

    def close(self):
        self.inner.close()

    def get_state(self):
        token = ("state", self.inner._x.copy())
        self.live_tokens.add(id(token))
        return token

    def set_state(self, token):
        assert id(token) in self.live_tokens, "set_state with a freed token"
        self.inner._x[:] = token[1]

    def free_state(self, token):
        self.live_tokens.remove(id(token))


class ExactAffinePlant:
    """``ẋ = A x + B u + g`` stepped exactly (u held): the FD linearisation must recover it."""

    def __init__(self, A, B, g):
        self.A, self.B, self.g = A, B, g
        n = A.shape[0]
        self.input_names = tuple(f"u{i}" for i in range(B.shape[1]))
        self.output_names = tuple(f"x{i}" for i in range(n))
        self._x = np.zeros(n)

    def reset(self, x0=None):
        self._x[:] = 0.0 if x0 is None else x0
        return self._x.copy()

    def step(self, t, h, u):
        n, m = self.B.shape
        M = np.zeros((n + m + 1, n + m + 1))
        M[:n, :n], M[:n, n:n + m], M[:n, -1] = self.A, self.B, self.g
        self._x[:] = (scipy.linalg.expm(M * h) @ np.concatenate([self._x, u, [1.0]]))[:n]
        return self._x

    def drift(self, y):
        return self.A @ y + self.g

    def close(self):
        pass


# --- linearisation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("x_op", [np.zeros(4), np.random.default_rng(3).uniform(-2, 2, 4)])
def test_control_linearize_matches_analytic_jacobian(x_op):
    A, B, f_op = linearize_builtin(x_op)
    np.testing.assert_allclose(A, jacobian(x_op), atol=1e-5)     # forward differences, eps = 1e-7
    np.testing.assert_allclose(B, np.eye(4), atol=1e-7)
    np.testing.assert_allclose(f_op, builtin_drift(x_op), rtol=0, atol=0)


def test_linearize_nonlinear_generic():
    M = np.array([[0.0, 1.0], [-2.0, -0.5]])
    A, B, f_op = linearize_nonlinear(lambda x: M @ x + np.array([1.0, 0.0]), 2, x_op=[1.0, 2.0], u_op=[3.0, 0.0])
    np.testing.assert_allclose(A, M, atol=1e-6)
    np.testing.assert_allclose(B, np.eye(2), atol=1e-7)
    np.testing.assert_allclose(f_op, M @ [1.0, 2.0] + [1.0, 0.0])
    with pytest.raises(ConfigError, match="x_op"):
        linearize_nonlinear(lambda x: x, 2, x_op=[1.0, 2.0, 3.0])


def test_fd_recovers_an_exact_affine_step():
    rng = np.random.default_rng(1)
    A, B, g = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=3)
    plant = StatefulPlant(ExactAffinePlant(A, B, g))
    plant.reset([0.5, -0.5, 1.0])
    x_op, u_op = rng.normal(size=3), rng.normal(size=3)
    Phi, Gamma, c = linearize_discrete_fd(plant, x_op, u_op, 0.0, 0.05)
    Phi_x, Gamma_x = expm_step(A, B, 0.05)
    np.testing.assert_allclose(Phi, Phi_x, atol=1e-8)
    np.testing.assert_allclose(Gamma, Gamma_x, atol=1e-8)
    # c is the one unperturbed step; the Euler equivalent is the continuous model to O(h).
    ref = ExactAffinePlant(A, B, g)
    ref.reset(x_op)
    np.testing.assert_allclose(c, ref.step(0.0, 0.05, u_op), atol=1e-12)
    Ae, Be, fe = euler_equivalent(Phi, Gamma, c, x_op, u_op, 0.05)
    assert np.abs(Ae - A).max() < 0.1 * np.abs(A).max() and np.abs(Be - B).max() < 0.1 * np.abs(B).max()


@pytest.mark.parametrize("x_op", [np.zeros(4), np.random.default_rng(1).uniform(-1, 1, 4)])
def test_fd_step_of_paper_plant_matches_expm(x_op):
    errors = []
    for h in (1e-3, 1e-2):
        plant = StatefulPlant(FourStatePlant(d_amp=0.0))
        before = plant.reset([1.0, 2.0, 3.0, 4.0])
        Phi, Gamma, c = linearize_discrete_fd(plant, x_op, np.zeros(4), 0.0, h)
        A, B, f_op = linearize_builtin(x_op)
        Phi_x, Gamma_x = expm_step(A, B, h)
        # The step map's Jacobian differs from expm(A h) by (h²/2)·(∂J/∂x · f): O(h²) off equilibrium.
        assert np.abs(Phi - Phi_x).max() < 100 * h ** 2
        assert np.abs(Gamma - Gamma_x).max() < 100 * h ** 3
        np.testing.assert_allclose(c, x_op + h * f_op, atol=100 * h ** 2)
        errors.append(np.abs(Phi - Phi_x).max())
        # Restored and every saved state freed.
        np.testing.assert_array_equal(plant.inner._x, before)
        assert not plant.live_tokens
    assert 50 < errors[1] / errors[0] < 200          # second order: ×100 for ×10 in h


def test_fd_needs_get_set_state():
    for plant in (FourStatePlant(), type("NoState", (StatefulPlant,), {"can_get_set_state": False})(FourStatePlant())):
        with pytest.raises(ConfigError) as info:
            linearize_discrete_fd(plant, np.zeros(4), np.zeros(4), 0.0, H)
        msg = str(info.value)
        assert "\n" not in msg and "cannot be linearised" in msg and "canGetAndSetFMUstate" in msg
        assert "[controller.lqr] A = [[...]] and B = [[...]]" in msg
    assert "FourStatePlant" in msg or "mock" in msg
    with pytest.raises(ConfigError, match="FourStatePlant"):
        lqr_for_plant_fd(FourStatePlant(), H, 1.0, 0.01)


def test_the_plant_chooses_its_model():
    """A plant that declares save/restore of its state is linearised by finite differences of one step,
    one that does not by its drift function."""
    x_op = np.array([0.1, -0.2, 0.3, 0.0])
    by_drift = lqr_for_plant(FourStatePlant(), H, 1.0, 0.01, "discrete", "model", x_op)
    ref = lqr_for_drift(builtin_drift, 4, H, 1.0, 0.01, "discrete", "model", x_op)
    np.testing.assert_array_equal(by_drift.K, ref.K)
    stateful = StatefulPlant(FourStatePlant(d_amp=0.0))
    stateful.reset()
    by_step = lqr_for_plant(stateful, H, 1.0, 0.01, "discrete", "model", x_op)
    np.testing.assert_array_equal(by_step.K, lqr_for_plant_fd(stateful, H, 1.0, 0.01, "discrete", "model", x_op).K)
    assert not np.array_equal(by_step.K, ref.K)          # a different model: not the drift path
    no_state = type("NoState", (StatefulPlant,), {"can_get_set_state": False})(FourStatePlant())
    with pytest.raises(ConfigError, match="cannot be linearised"):
        lqr_for_plant(no_state, H, 1.0, 0.01, "discrete")


@pytest.mark.parametrize("name, kind", [("four_state_fmi2", "cs"), ("four_state_fmi3", "me")])
def test_fd_of_the_project_fmus(fmu_dir, name, kind):
    """On a real FMU (get/set FMU state): the same step model as the built-in plant, and a bitwise restore."""
    from plants.fmu.plant import FMUPlant

    runs = []
    for linearise in (False, True):
        with FMUPlant(fmu_dir[name], U_NAMES, X_NAMES, kind=kind) as plant:
            plant.reset([1.0, -2.0, 0.5, 3.0])
            for k in range(10):
                plant.step(k * H, H, np.ones(4))
            if linearise:
                Phi, Gamma, c = linearize_discrete_fd(plant, np.zeros(4), np.zeros(4), plant.t0, H)
            runs.append([plant.step(k * H, H, np.ones(4)).copy() for k in range(10, 20)])
    np.testing.assert_array_equal(runs[0], runs[1])
    mock = StatefulPlant(FourStatePlant())
    mock.reset()
    Phi_m, Gamma_m, c_m = linearize_discrete_fd(mock, np.zeros(4), np.zeros(4), 0.0, H)
    np.testing.assert_allclose(Phi, Phi_m, atol=1e-8)
    np.testing.assert_allclose(Gamma, Gamma_m, atol=1e-8)
    np.testing.assert_allclose(c, c_m, atol=1e-12)


def test_fd_plant_not_yet_reset_is_left_reset():
    class Fresh(StatefulPlant):
        started = False

        def reset(self, x0=None):
            self.started = True
            return super().reset(x0)

        def get_state(self):
            if not self.started:
                raise RuntimeError("not instantiated")
            return super().get_state()

    plant = Fresh(FourStatePlant(x0=(1.0, 0.0, 0.0, 0.0)))
    linearize_discrete_fd(plant, np.zeros(4), np.zeros(4), 0.0, H)
    np.testing.assert_array_equal(plant.inner._x, [1.0, 0.0, 0.0, 0.0])
    assert not plant.live_tokens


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
    rec = Recorder(n, 100, 4, H, 10.0, drift=plant.drift)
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
