"""The fixed-step master: exact time grid, order of operations, how runs end."""

import numpy as np
import pytest

from cosim.loop.master import FAILED, TERMINATED, TRUNCATED, simulate
from lbkan_fmu.errors import RunError
from tests.mocks import ConstantController, IntegratorPlant, TrajectoryObserver


def zero_reference(n):
    z = np.zeros(n)
    return lambda t: (z, z)


class TimeObserver:
    def __init__(self, n):
        self.t = np.empty(n)
        self.finished = None

    def observe(self, k, t, x, xd, u, sample):
        self.t[k] = t

    def finish(self, steps, status):
        self.finished = (steps, status)


def test_time_grid_is_exact_after_ten_thousand_steps():
    n, t0, h = 10_000, 0.1, 1e-3
    obs = TimeObserver(n)
    out = simulate(IntegratorPlant(1), ConstantController(1), zero_reference(1), t0, h, n, [obs])
    k = np.arange(n)
    assert np.array_equal(obs.t, t0 + k * h)          # bitwise: t_k = t0 + k h, never accumulated
    assert out.t_end == t0 + n * h and out.status == TRUNCATED
    accumulated = t0 + np.cumsum(np.full(n, h)) - h    # what t += h would have given
    assert not np.array_equal(accumulated, obs.t)     # ... which is measurably different


def test_closed_form_solution_of_the_integrator_loop():
    """ẋ = u with u = −2x (a proportional controller): x_k = x_0 (1 − 2h)^k exactly."""

    class Proportional(ConstantController):
        def step(self, t, x, xd, xd_dot):
            self.phi_hat = np.zeros(self.n)
            return -2.0 * x

    obs = TrajectoryObserver()
    h, n = 0.01, 300
    simulate(IntegratorPlant(2), Proportional(2), zero_reference(2), 0.0, h, n, [obs], x0=np.array([1.0, -3.0]))
    x = np.array(obs.x)
    expected = np.array([1.0, -3.0]) * (1 - 2 * h) ** np.arange(n)[:, None]
    assert np.allclose(x, expected, rtol=1e-12)


def test_plant_termination_ends_the_run_cleanly():
    obs = TrajectoryObserver()
    out = simulate(IntegratorPlant(2, end_at=500), ConstantController(2), zero_reference(2), 0.0, 1e-3, 1000, [obs])
    assert out.status == TERMINATED and out.steps == 500
    assert out.t_end == pytest.approx(0.5)
    # The sample of the step the plant refused (the state at the stop) is kept, the step not counted.
    assert obs.finished == (501, TERMINATED)
    assert len(obs.t) == 501


def test_divergence_marks_the_run_failed():
    obs = TrajectoryObserver()
    out = simulate(IntegratorPlant(2, nan_at=10), ConstantController(2), zero_reference(2), 0.0, 1e-3, 100, [obs])
    assert out.status == FAILED and out.steps == 10 and "non-finite" in out.message
    assert obs.finished == (10, FAILED)


def test_plant_error_propagates_after_observers_finish():
    class Broken(IntegratorPlant):
        def step(self, t, h, u):
            if t > 0.0045:
                raise RunError("plant broke")
            return super().step(t, h, u)

    obs = TrajectoryObserver()
    with pytest.raises(RunError, match="broke"):
        simulate(Broken(2), ConstantController(2), zero_reference(2), 0.0, 1e-3, 100, [obs])
    assert obs.finished == (5, FAILED)
