"""The order-2 rivals (lbkan_fmu/mechanical.py): computed torque on the arm, PD + ff, the gains rule."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from lbkan_fmu.mechanical import ComputedTorque, PDFeedforward, gains_from_bandwidth
from lbkan_fmu.protocol import Controller, check_controller
from plants.arm import ArmPlant
from plants.arm_model import acceleration, arm_params, nominal_terms


def critically_damped(e0, de0, w, t):
    """``e(t)`` of ``ë + 2ω ė + ω² e = 0`` (ζ = 1), per joint."""
    return (e0 + (de0 + w * e0) * t) * np.exp(-w * t)


def closed_loop(ctrl, step, x0, xd_of, h, n_steps):
    """``x`` (n_steps + 1, 4) of ``ctrl`` on the plant ``step(t, h, x, u) -> x`` with τ held over a step."""
    ctrl.reset()
    xs = [np.array(x0, dtype=float)]
    for k in range(n_steps):
        t = k * h
        xd, xd_dot = xd_of(t)
        u = ctrl.step(t, xs[-1], xd, xd_dot)
        xs.append(step(t, h, xs[-1], np.array(u, copy=True)))
    return np.array(xs)


def test_gains_from_bandwidth_give_the_characteristic_polynomial():
    kp, kd = gains_from_bandwidth([4.0, 10.0], 0.7, 2)
    for w, z, a, b in zip((4.0, 10.0), (0.7, 0.7), kp, kd):
        roots = np.roots([1.0, b, a])
        np.testing.assert_allclose(sorted(abs(roots)), [w, w], rtol=1e-12)          # |s| = ω
        np.testing.assert_allclose(-roots.real / abs(roots), [z, z], rtol=1e-12)    # ζ = −Re s / |s|
    with pytest.raises(ValueError, match="bandwidth and damping must be > 0"):
        gains_from_bandwidth(0.0, 1.0, 2)


def test_computed_torque_with_the_exact_model_gives_the_linear_error_dynamics():
    """Exact model (payload 1, d = 0): e obeys ë + K_d ė + K_p e = 0 up to the torque's zero-order hold,
    O(h); a regulation run from e(0) ≠ 0 against the closed form, at h and h/2 (the gap halves)."""
    p, w = arm_params(), 8.0
    kp, kd = gains_from_bandwidth(w, 1.0, 2)
    qd = np.array([0.3, -0.6])
    xd, zero = np.concatenate([qd, [0.0, 0.0]]), np.zeros(4)
    x0 = np.array([0.8, 0.1, -0.5, 0.4])
    gaps = []
    for h in (2e-3, 1e-3):
        plant = ArmPlant(p, d_amp=0.0)
        plant.reset(x0)

        def step(t, h, x, u):
            plant.set_x(x)
            return plant.step(t, h, u).copy()
        n_steps = round(1.5 / h)
        xs = closed_loop(ComputedTorque(partial(nominal_terms, p), kp, kd), step, x0, lambda t: (xd, zero), h,
                         n_steps)
        t = h * np.arange(n_steps + 1)
        exact = critically_damped((x0[:2] - qd)[None, :], x0[2:][None, :], w, t[:, None])
        gaps.append(np.max(np.abs(xs[:, :2] - qd - exact)))
    assert gaps[1] < 5e-3 and 1.7 < gaps[0] / gaps[1] < 2.3, gaps


def test_computed_torque_output_and_estimate():
    """τ = M̂(q)(q̈d − K_d ė − K_p e) + ĥ; Φ̂ the nominal drift −M̂⁻¹ĥ, the arm's f at zero torque."""
    p = arm_params()
    ct = ComputedTorque(partial(nominal_terms, p), [25.0, 36.0], [10.0, 12.0])
    ct.reset()
    x, xd, xd_dot = np.array([0.2, 0.5, -0.1, 0.3]), np.array([0.1, 0.4, 0.0, 0.2]), np.array([0.0, 0.2, 1.0, -2.0])
    tau = ct.step(0.0, x, xd, xd_dot)
    a = xd_dot[2:] - np.array([10.0, 12.0]) * (x[2:] - xd[2:]) - np.array([25.0, 36.0]) * (x[:2] - xd[:2])
    k = np.empty(4)
    acceleration.py_func(p, x, tau[0], tau[1], np.zeros(2), k)
    np.testing.assert_allclose(k[2:], a, rtol=1e-12, atol=1e-12)     # the model's q̈ is the commanded one
    f = ArmPlant(p).drift(x)[2:]
    np.testing.assert_allclose(ct.sample.phi_hat, f, rtol=1e-12, atol=1e-12)
    assert ct.order == 2 and ct.n == 2 and ct.get_params().shape == (0,)


def test_pd_feedforward_on_a_double_integrator_tracks_as_the_closed_form():
    """q̈ = v, exact zero-order-hold steps: e of a sinusoid's tracking from e(0) ≠ 0 is the critically
    damped closed form within O(h)."""
    w, h, n_steps = 6.0, 1e-3, 2000
    kp, kd = gains_from_bandwidth(w, 1.0, 1)
    ctrl = PDFeedforward(kp, kd)

    def step(t, h, x, u):
        return np.array([x[0] + h * x[1] + 0.5 * h * h * u[0], x[1] + h * u[0]])

    def xd_of(t):
        return np.array([np.sin(2 * t), 2 * np.cos(2 * t)]), np.array([2 * np.cos(2 * t), -4 * np.sin(2 * t)])
    x0 = np.array([0.5, 0.0])
    xs = closed_loop(ctrl, step, x0, xd_of, h, n_steps)
    t = h * np.arange(n_steps + 1)
    e = xs[:, 0] - np.sin(2 * t)
    exact = critically_damped(x0[0] - 0.0, x0[1] - 2.0, w, t)
    assert np.max(np.abs(e - exact)) < 10 * h and np.max(np.abs(e[:100])) > 0.3


def test_misuse():
    ctrl = PDFeedforward([1.0, 1.0], [2.0, 2.0])
    with pytest.raises(RuntimeError, match="step\\(\\) before reset\\(\\)"):
        ctrl.step(0.0, np.zeros(4), np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match="kp and kd must be n values > 0"):
        PDFeedforward([1.0, -1.0], [2.0, 2.0])
    with pytest.raises(ValueError, match="pd_ff has no parameters"):
        ctrl.reset(np.ones(3))


def test_both_meet_the_order_2_controller_contract():
    p = arm_params()
    for make in (lambda: ComputedTorque(partial(nominal_terms, p), [25.0, 36.0], [10.0, 12.0]),
                 lambda: PDFeedforward([25.0, 36.0], [10.0, 12.0])):
        assert isinstance(make(), Controller)
        check_controller(make)
