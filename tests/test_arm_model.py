"""The arm's rigid-body model (plants/arm_model.py) against the Lagrangian, and the built-in arm plant."""

from __future__ import annotations

import numpy as np
import pytest

from lbkan_fmu.errors import ConfigError
from plants import Plant, check_plant
from plants.arm import ArmPlant
from plants.arm_model import (FV1, FV2, PARAM_NAMES, acceleration, arm_params, coriolis_matrix, gravity,
                              mass_matrix, nominal_terms)

P = arm_params(payload=1.3, m1=1.1, lc2=0.22)
STATES = np.random.default_rng(11).uniform(-2, 2, size=(6, 4))


def _m(p, q):
    out = np.empty((2, 2))
    mass_matrix.py_func(p, np.asarray(q, float), out)
    return out


def kinetic_energy(p, q, qd, eps=1e-6):
    """T from the links' centre-of-mass velocities (central differences of their positions) and ω."""
    m1, m2, l1, lc1, lc2, i1, i2 = (p[PARAM_NAMES.index(k)] for k in ("m1", "m2", "l1", "lc1", "lc2", "i1", "i2"))
    m2 = m2 * p[PARAM_NAMES.index("payload")]

    def centres(q):
        a, b = q[0], q[0] + q[1]
        c1 = lc1 * np.array([np.cos(a), np.sin(a)])
        c2 = l1 * np.array([np.cos(a), np.sin(a)]) + lc2 * np.array([np.cos(b), np.sin(b)])
        return c1, c2
    (p1, p2), (n1, n2) = centres(q + eps * qd), centres(q - eps * qd)
    v1, v2 = (p1 - n1) / (2 * eps), (p2 - n2) / (2 * eps)
    return 0.5 * m1 * v1 @ v1 + 0.5 * m2 * v2 @ v2 + 0.5 * i1 * qd[0] ** 2 + 0.5 * i2 * (qd[0] + qd[1]) ** 2


def potential_energy(p, q):
    m1, m2, l1, lc1, lc2, g = (p[PARAM_NAMES.index(k)] for k in ("m1", "m2", "l1", "lc1", "lc2", "g"))
    m2 = m2 * p[PARAM_NAMES.index("payload")]
    return m1 * g * lc1 * np.sin(q[0]) + m2 * g * (l1 * np.sin(q[0]) + lc2 * np.sin(q[0] + q[1]))


@pytest.mark.parametrize("x", STATES)
def test_mass_matrix_is_the_kinetic_energy(x):
    q, qd = x[:2], x[2:]
    m = _m(P, q)
    assert np.array_equal(m, m.T) and np.all(np.linalg.eigvalsh(m) > 0)
    assert abs(0.5 * qd @ m @ qd - kinetic_energy(P, q, qd)) < 1e-8


@pytest.mark.parametrize("x", STATES)
def test_gravity_is_the_potential_gradient(x):
    q, eps, g = x[:2], 1e-6, np.empty(2)
    gravity.py_func(P, q, g)
    fd = [(potential_energy(P, q + eps * e) - potential_energy(P, q - eps * e)) / (2 * eps) for e in np.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("x", STATES)
def test_coriolis_is_christoffel_and_mdot_minus_2c_is_skew(x):
    q, qd, eps = x[:2], x[2:], 1e-6
    dm = [(_m(P, q + eps * e) - _m(P, q - eps * e)) / (2 * eps) for e in np.eye(2)]     # dm[k] = ∂M/∂q_k
    christoffel = np.array([sum(0.5 * (dm[k][i, j] + dm[j][i, k] - dm[i][j, k]) * qd[j] * qd[k]
                                for j in range(2) for k in range(2)) for i in range(2)])
    c = np.empty((2, 2))
    coriolis_matrix.py_func(P, q, qd, c)
    np.testing.assert_allclose(c @ qd, christoffel, rtol=0, atol=1e-8)
    mdot = dm[0] * qd[0] + dm[1] * qd[1]
    np.testing.assert_allclose(mdot - 2 * c, -(mdot - 2 * c).T, rtol=0, atol=1e-8)


@pytest.mark.parametrize("x", STATES)
def test_acceleration_solves_the_equation_of_motion(x):
    tau, k = np.array([1.5, -0.7]), np.empty(4)
    acceleration.py_func(P, x, tau[0], tau[1], np.array([0.01, -0.02]), k)
    m, rest = nominal_terms(P, x)
    assert np.array_equal(k[:2], x[2:])
    np.testing.assert_allclose(m @ (k[2:] - [0.01, -0.02]) + rest, tau, rtol=1e-12, atol=1e-12)
    compiled = np.empty(4)
    acceleration(P, x, tau[0], tau[1], np.array([0.01, -0.02]), compiled)
    np.testing.assert_allclose(compiled, k, rtol=1e-14, atol=1e-14)


def test_energy_balance_along_a_run():
    """dE/dt = q̇ᵀτ − q̇ᵀFq̇: without friction and torque E is conserved up to RK4's O(h⁴) (a 3-s chaotic
    fall, |q̇| up to 40 rad/s: the drift shrinks 16-fold as h halves); with both, E(T) − E(0) is the
    integral of the power (trapezoid on the samples)."""
    def energy(p, x):
        return 0.5 * x[2:] @ _m(p, x[:2]) @ x[2:] + potential_energy(p, x[:2])

    free = arm_params(fv1=0.0, fv2=0.0, payload=1.3)
    drifts = []
    for h in (1e-3, 5e-4):
        plant = ArmPlant(free, x0=[0.3, 1.0, 0.0, 0.0], d_amp=0.0)
        xs = [plant.reset()] + [plant.step(k * h, h, np.zeros(2)).copy() for k in range(round(3 / h))]
        e = [energy(free, x) for x in xs]
        drifts.append(max(e) - min(e))
        assert np.ptp([x[1] for x in xs]) > 0.5
    assert drifts[1] < 2e-7 and 12 < drifts[0] / drifts[1] < 20, drifts

    h, n = 1e-3, 3000

    plant = ArmPlant(P, x0=[0.3, 1.0, 0.0, 0.0], d_amp=0.0)
    tau = np.array([0.8, -0.3])
    xs = np.array([plant.reset()] + [plant.step(k * h, h, tau).copy() for k in range(n)])
    power = xs[:, 2:] @ tau - P[FV1] * xs[:, 2] ** 2 - P[FV2] * xs[:, 3] ** 2
    work = h * (power.sum() - 0.5 * (power[0] + power[-1]))
    assert abs(energy(P, xs[-1]) - energy(P, xs[0]) - work) < 1e-5


def test_meets_the_plant_contract_and_drift_is_zero_torque():
    plant = ArmPlant(P, x0=[0.1, 0.2, 0.0, 0.0])
    assert isinstance(plant, Plant) and (plant.input_names, plant.output_names) == (
        ("tau1", "tau2"), ("q1", "q2", "dq1", "dq2"))
    y = np.array([0.2, -0.4, 0.5, 1.0])
    f, k = plant.drift(y), np.empty(4)
    acceleration.py_func(P, y, 0.0, 0.0, np.zeros(2), k)
    assert np.array_equal(f, k) and f.shape == (4,)
    check_plant(plant)


@pytest.mark.parametrize("values, message", [
    ({"m2": 0.0}, "m2 must be > 0, got 0.0"), ({"fv1": -0.1}, "fv1 must be >= 0, got -0.1"),
    ({"payload": -1.0}, "payload must be > 0"),
])
def test_bad_parameters_are_refused(values, message):
    with pytest.raises(ConfigError, match=f"arm plant parameters: {message}"):
        ArmPlant(arm_params(**values))
    with pytest.raises(KeyError, match="unknown arm parameter 'mass'"):
        arm_params(mass=1.0)
