"""The built-in plant: contract, drift, and integrators against an independent ODE solver."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lbkan_fmu.errors import ConfigError
from plants import FourStatePlant, check_plant


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_conformance(integrator):
    check_plant(FourStatePlant(x0=(1.0, -2.0, 0.5, 3.0), integrator=integrator))


def true_rhs(t, x, u, d_amp=0.1, d_freq=0.5):
    f = np.array([
        4 * np.tanh(x[0] + np.sin(np.pi * x[1])),
        5 * np.exp(-(x[1] ** 2 + x[2] ** 2)) - 2,
        3 * np.sin(np.pi * (x[0] + x[3])) + 2 * np.cos(np.pi * (x[2] + x[1])),
        4 / (1 + np.exp(-(x[0] - x[1]))) + np.sin(2 * x[3]) - 2,
    ])
    return f + u + d_amp * np.cos(d_freq * t)


def test_drift_is_the_paper_f():
    plant = FourStatePlant()
    x = np.array([0.3, -1.2, 2.0, 0.7])
    assert np.allclose(plant.drift(x), true_rhs(0.0, x, np.zeros(4), d_amp=0.0), rtol=1e-15)


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("rk4", 4)])
def test_convergence_order_against_solve_ivp(integrator, order):
    x0 = np.array([0.5, -0.4, 0.3, 0.2])
    u = np.array([0.1, -0.2, 0.3, 0.0])
    T = 0.2
    exact = solve_ivp(true_rhs, (0, T), x0, args=(u,), rtol=1e-13, atol=1e-13, method="DOP853").y[:, -1]
    errors = []
    for n in (20, 40):
        plant = FourStatePlant(x0=x0, integrator=integrator)
        x = plant.reset()
        h = T / n
        for k in range(n):
            x = plant.step(k * h, h, u)
        errors.append(np.abs(x - exact).max())
    assert np.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.3)


def test_substeps_equal_smaller_steps():
    x0 = np.array([0.5, -0.4, 0.3, 0.2])
    u = np.array([0.1, -0.2, 0.3, 0.0])
    a = FourStatePlant(x0=x0, n_substeps=4)
    a.reset()
    xa = a.step(0.0, 4e-3, u).copy()
    b = FourStatePlant(x0=x0)
    b.reset()
    for s in range(4):
        xb = b.step(s * 1e-3, 1e-3, u)
    assert np.allclose(xa, xb, rtol=0, atol=1e-15)


def test_bad_plant_arguments():
    with pytest.raises(ConfigError, match="integrator"):
        FourStatePlant(integrator="rk45")
    with pytest.raises(ConfigError, match="x0"):
        FourStatePlant(x0=(1.0, 2.0))
    with pytest.raises(ConfigError, match="n_substeps"):
        FourStatePlant(n_substeps=0)


def test_the_plant_step_of_the_fused_loop_calls_no_reshape_helper():
    """``advance_known`` takes :func:`~plants.four_state.scratch`'s ``work`` as it is: a ``reshape`` in
    compiled code calls numba's C helper for the strides (``numba_attempt_nocopy_reshape``) on every call,
    once a step of the fused loop.  Compiled afresh here: cached code cannot be inspected."""
    from numba import njit

    from plants.four_state import PlantParams, advance_known, scratch

    options = {k: v for k, v in advance_known.targetoptions.items() if k != "nopython"}   # njit's own
    fresh = njit(**options)(advance_known.py_func)
    work, pt = scratch(1)
    x, f = np.array([0.3, -1.2, 2.0, 0.7]), np.zeros(4)
    f[:] = FourStatePlant().drift(x)
    fresh(0.0, 1e-3, x, np.zeros(4), f, PlantParams(0.1, 0.5, 1, 1), work, pt)
    assert np.all(np.isfinite(x))
    assert "numba_attempt_nocopy_reshape" not in fresh.inspect_llvm(fresh.signatures[0])
