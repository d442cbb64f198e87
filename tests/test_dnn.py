"""Lb-DNN baseline (SPEC §5): Jacobian, kernels, controller contract and a closed-loop smoke run."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lbkan_fmu.controller import LyapunovController
from lbkan_fmu.controller import LbDNNController
from lbkan_fmu.networks.dnn import DNN
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.protocol import check_controller
from tests.numeric import central_fd

widths_st = st.lists(st.integers(1, 5), min_size=2, max_size=5).map(tuple)
bounded = settings(max_examples=30, deadline=None)


def numpy_forward(widths, x, theta):
    """Independent statement of the network: unpack θ column by column and run the layers."""
    phi, start = np.append(x, 1.0), 0
    for j in range(len(widths) - 1):
        size = (widths[j] + 1) * widths[j + 1]
        V = theta[start:start + size].reshape(widths[j + 1], widths[j] + 1).T     # vec stacks columns
        start += size
        z = V.T @ phi
        phi = z if j == len(widths) - 2 else np.append(np.tanh(z), 1.0)
    assert start == theta.size
    return phi


def draw(widths, seed):
    net = DNN(widths)
    rng = np.random.default_rng(seed)
    return net, rng.uniform(-2, 2, widths[0]), rng.uniform(-1, 1, net.num_params), rng.normal(size=widths[-1])


@bounded
@given(widths_st, st.integers(0, 2**32 - 1))
def test_param_jacobian_matches_central_differences(widths, seed):
    net, x, theta, _ = draw(widths, seed)
    J = net.param_jacobian(x, theta)
    assert J.shape == (widths[-1], net.num_params)
    J_fd = central_fd(lambda t: net.forward(x, t), theta)
    assert np.linalg.norm(J - J_fd) <= 1e-6 * np.linalg.norm(J_fd)


@bounded
@given(widths_st, st.integers(0, 2**32 - 1))
def test_vjp_is_jacobian_transpose_times_e(widths, seed):
    net, x, theta, e = draw(widths, seed)
    np.testing.assert_allclose(net.vjp(x, theta, e), net.param_jacobian(x, theta).T @ e, rtol=1e-12, atol=1e-13)


@bounded
@given(widths_st, st.integers(0, 2**32 - 1))
def test_kernel_forward_matches_dense_forward(widths, seed):
    net, x, theta, _ = draw(widths, seed)
    np.testing.assert_allclose(net.forward(x, theta), numpy_forward(widths, x, theta), rtol=1e-13, atol=1e-14)


def test_sizes_and_layout():
    net = DNN()
    assert net.widths == (4, 5, 5, 5, 4) and net.num_params == 5 * 5 + 6 * 5 + 6 * 5 + 6 * 4
    assert net.state_size == 0 and net.kind == 1
    theta = np.arange(net.num_params, dtype=float)
    V0 = net.layer_matrix(theta, 0)
    assert V0.shape == (5, 5) and V0[1, 0] == 1.0 and V0[0, 1] == 5.0     # column-major vec
    with pytest.raises(ConfigError):
        DNN((4,))
    with pytest.raises(ConfigError):
        LbDNNController(DNN((4, 5, 3)), 1e-3, np.zeros(DNN((4, 5, 3)).num_params))


def test_controller_step_is_the_control_and_update_law():
    net = DNN()
    rng = np.random.default_rng(3)
    theta0 = net.init_params(rng)
    ctrl = LbDNNController(net, 1e-3, theta0)
    assert type(ctrl) is LyapunovController and ctrl.name == "lbdnn" and ctrl.gains.gamma == 6.0
    ctrl.reset()
    x, xd, xd_dot = rng.uniform(-2, 2, (3, 4))
    u = ctrl.step(0.0, x, xd, xd_dot).copy()
    g = ctrl.gains
    e = x - xd
    phi = numpy_forward(net.widths, x, theta0)
    np.testing.assert_allclose(ctrl.phi_hat, phi, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(u, -phi - g.k_e * e - g.k_s * np.sign(e) + xd_dot, rtol=1e-13, atol=1e-13)
    # ‖θ̂‖ stays well inside the ball: the update is the plain Euler step.
    theta1 = theta0 + 1e-3 * g.gamma * net.param_jacobian(x, theta0).T @ e
    np.testing.assert_allclose(ctrl.get_params(), theta1, rtol=1e-13, atol=1e-15)


def test_controller_contract():
    net = DNN()
    theta0 = net.init_params(np.random.default_rng(0))
    check_controller(lambda: LbDNNController(net, 1e-3, theta0))
