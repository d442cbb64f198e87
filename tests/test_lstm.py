"""Lb-LSTM baseline (SPEC §5): Jacobian, kernels, carried state, controller contract, closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lbkan_fmu.controller import LyapunovController
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.controller import LbLSTMController
from lbkan_fmu.networks.lstm import LSTM
from lbkan_fmu.protocol import check_controller
from tests.numeric import central_fd

shape_st = st.tuples(st.integers(1, 5), st.integers(1, 6))         # (n, units)
bounded = settings(max_examples=30, deadline=None)


def numpy_cell(n, U, x, theta, h_prev, c_prev):
    """Independent statement of the cell: unpack θ in the documented order f, i, o, c, h."""
    m = n + U + 1
    W = [theta[q * m * U:(q + 1) * m * U].reshape(U, m).T for q in range(4)]     # vec stacks columns
    Wh = theta[4 * m * U:].reshape(n, U + 1).T
    assert Wh.size == theta.size - 4 * m * U == (U + 1) * n
    zeta = np.concatenate([x, h_prev, [1.0]])
    sig = lambda z: 1.0 / (1.0 + np.exp(-z))
    f, i, o = (sig(Wq.T @ zeta) for Wq in W[:3])
    c = f * c_prev + i * np.tanh(W[3].T @ zeta)
    h = o * np.tanh(c)
    return Wh.T @ np.append(h, 1.0), h, c


def draw(shape, seed):
    net = LSTM(*shape)
    rng = np.random.default_rng(seed)
    return (net, rng.uniform(-2, 2, net.n), rng.uniform(-1, 1, net.num_params),
            rng.uniform(-1, 1, net.state_size), rng.normal(size=net.n))


@bounded
@given(shape_st, st.integers(0, 2**32 - 1))
def test_param_jacobian_matches_central_differences(shape, seed):
    net, x, theta, state, _ = draw(shape, seed)
    J = net.param_jacobian(x, theta, state)
    assert J.shape == (net.n, net.num_params)
    J_fd = central_fd(lambda t: net.forward(x, t, state), theta)      # ĥ, ĉ held fixed
    assert np.linalg.norm(J - J_fd) <= 1e-6 * np.linalg.norm(J_fd)


@bounded
@given(shape_st, st.integers(0, 2**32 - 1))
def test_vjp_is_jacobian_transpose_times_e(shape, seed):
    net, x, theta, state, e = draw(shape, seed)
    np.testing.assert_allclose(net.vjp(x, theta, e, state), net.param_jacobian(x, theta, state).T @ e,
                               rtol=1e-12, atol=1e-13)


@bounded
@given(shape_st, st.integers(0, 2**32 - 1))
def test_kernel_forward_and_next_state_match_dense(shape, seed):
    net, x, theta, state, _ = draw(shape, seed)
    U = net.units
    phi, h, c = numpy_cell(net.n, U, x, theta, state[:U], state[U:])
    np.testing.assert_allclose(net.forward(x, theta, state), phi, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(net.next_state(x, theta, state), np.concatenate([h, c]), rtol=1e-13, atol=1e-15)


def test_sizes_and_layout():
    net = LSTM()
    assert (net.n, net.units, net.widths, net.state_size, net.kind) == (4, 5, (4, 4), 10, 2)
    assert net.num_params == 4 * 10 * 5 + 6 * 4
    W = net.matrices(np.arange(net.num_params, dtype=float))
    assert W["f"][1, 0] == 1.0 and W["f"][0, 1] == 10.0 and W["i"][0, 0] == 50.0 and W["h"][0, 0] == 200.0
    assert W["h"].shape == (6, 4) and W["h"][0, 1] == 206.0
    with pytest.raises(ConfigError):
        LSTM(4, 0)
    with pytest.raises(ConfigError):
        net.forward(np.zeros(4), np.zeros(net.num_params), np.zeros(3))


def test_state_is_carried_between_steps():
    net = LSTM()
    rng = np.random.default_rng(5)
    theta0 = rng.uniform(-0.3, 0.3, net.num_params)     # larger than U(±0.1) so that h, c matter
    ctrl = LbLSTMController(net, 1e-3, theta0)
    assert type(ctrl) is LyapunovController and ctrl.name == "lblstm" and ctrl.gains.gamma == 20.0
    g = ctrl.gains
    xs = rng.uniform(-2, 2, (2, 3, 4))
    for _ in range(2):                                    # the second pass checks that reset zeroes h, c
        ctrl.reset()
        theta, h, c = theta0.copy(), np.zeros(5), np.zeros(5)
        for x, xd, xd_dot in xs:
            u = ctrl.step(0.0, x, xd, xd_dot)
            phi, h_new, c_new = numpy_cell(4, 5, x, theta, h, c)
            e = x - xd
            np.testing.assert_allclose(ctrl.phi_hat, phi, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(u, -phi - g.k_e * e - g.k_s * np.sign(e) + xd_dot, rtol=1e-12, atol=1e-12)
            # ‖θ̂‖ ≈ 2.6 < θ̄ and the step is small: the update is the plain Euler step.
            theta = theta + 1e-3 * g.gamma * net.param_jacobian(x, theta, np.concatenate([h, c])).T @ e
            np.testing.assert_allclose(ctrl.get_params(), theta, rtol=1e-12, atol=1e-14)
            h, c = h_new, c_new
            np.testing.assert_allclose(ctrl.kernel_arrays()[2], np.concatenate([h, c]), rtol=1e-13, atol=1e-15)
    assert np.abs(h).min() > 1e-3                         # the carried state was not trivially zero


def test_controller_contract():
    net = LSTM()
    theta0 = net.init_params(np.random.default_rng(0))
    check_controller(lambda: LbLSTMController(net, 1e-3, theta0))
