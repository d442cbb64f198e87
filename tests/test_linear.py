"""Linear baseline (docs/method.md §4): linearisation and the finite-difference step model."""

from __future__ import annotations

import numpy as np
import pytest

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear import (euler_equivalent,
    linearize_discrete_fd,
    linearize_nonlinear,
    lqr_for_drift,
    lqr_for_plant,
    lqr_for_plant_fd)
from plants.four_state import FourStatePlant

from tests.linear_helpers import (H, X_NAMES, U_NAMES, jacobian, builtin_drift, linearize_builtin, expm_step,
                                  StatefulPlant, ExactAffinePlant)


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
    from plants.fmu.plant import FMUPlant, FMUPlantOptions

    runs = []
    for linearise in (False, True):
        with FMUPlant(fmu_dir[name], U_NAMES, X_NAMES, options=FMUPlantOptions(kind=kind)) as plant:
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
