"""The KAN: closed-form Jacobians against finite differences, kernels against the paper's matrix form."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from lbkan_fmu import KAN
from lbkan_fmu.errors import ConfigError
from tests.numeric import central_fd

archs = st.tuples(
    st.lists(st.integers(1, 5), min_size=2, max_size=4),
    st.integers(1, 6),
    st.integers(0, 4),
    st.integers(0, 2**31 - 1),
)


def random_case(arch):
    widths, G, k, seed = arch
    rng = np.random.default_rng(seed)
    ranges = [(-8.0, 8.0)] + [(-2.0, 2.0)] * (len(widths) - 2)
    kan = KAN(tuple(widths), G, k, ranges)
    theta = kan.init_params(rng, -1.0, 1.0)
    x = rng.uniform(-8.5, 8.5, widths[0])
    return kan, theta, x, rng


@settings(max_examples=40, deadline=None)
@given(archs)
def test_param_jacobian_matches_central_differences(arch):
    kan, theta, x, _ = random_case(arch)
    J = kan.param_jacobian(x, theta)
    assert J.shape == (kan.widths[-1], kan.num_params)
    Jfd = central_fd(lambda th: kan.forward(x, th), theta)
    scale = max(np.abs(J).max(), 1e-3)
    assert np.abs(J - Jfd).max() / scale < 1e-6


@settings(max_examples=40, deadline=None)
@given(archs)
def test_vjp_kernel_equals_transposed_jacobian(arch):
    kan, theta, x, rng = random_case(arch)
    e = rng.normal(size=kan.widths[-1])
    J = kan.param_jacobian(x, theta)
    assert np.allclose(kan.vjp(x, theta, e), J.T @ e, rtol=1e-12, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(archs)
def test_input_jacobian_and_forward(arch):
    kan, theta, x, _ = random_case(arch)
    layers, out = kan._layers(x, theta)          # the paper's Ψ_l = θ_l X_l, step by step
    assert np.allclose(kan.forward(x, theta), out, rtol=1e-13, atol=1e-13)
    eye = np.eye(x.size)
    Jfd = np.array([(kan.forward(x + 1e-6 * eye[i], theta) - kan.forward(x - 1e-6 * eye[i], theta)) / 2e-6
                    for i in range(x.size)]).T
    Jx = kan.input_jacobian(x, theta)
    assert np.abs(Jx - Jfd).max() / max(np.abs(Jx).max(), 1e-3) < 1e-6


def test_paper_network_has_576_parameters_and_vec_layout():
    kan = KAN((4, 6, 4, 4))
    assert kan.num_params == 576
    theta = np.arange(576.0)
    th1 = kan.layer_matrix(theta, 0)
    assert th1.shape == (6, 4 * 9)
    # vec stacks columns: entry (j, c) at c * n_out + j.
    assert th1[2, 5] == 5 * 6 + 2


def test_single_layer_output_is_the_sum_of_its_edge_functions():
    kan = KAN((3, 2), grid_ranges=[(-2.0, 2.0)])
    theta = kan.init_params(np.random.default_rng(1), -1, 1)
    x = np.array([0.3, -1.7, 2.5])
    edges = [[kan.edge_function(theta, 0, j, i, x[i])[0] for i in range(3)] for j in range(2)]
    assert np.allclose(kan.forward(x, theta), np.sum(edges, axis=1))


def test_init_params_draws_uniformly_in_range():
    kan = KAN((4, 6, 4, 4))
    th = kan.init_params(np.random.default_rng(0))
    assert th.shape == (576,) and th.min() >= -0.1 and th.max() <= 0.1
    assert np.array_equal(th, kan.init_params(np.random.default_rng(0)))


@pytest.mark.parametrize("kwargs", [
    dict(widths=(4,)), dict(widths=(4, 0, 4)), dict(widths=(4, 4), grid_size=0),
    dict(widths=(4, 6, 4), grid_ranges=[(-1, 1)]), dict(widths=(4, 4), grid_ranges=[(1, -1)]),
])
def test_bad_architecture_is_a_config_error(kwargs):
    with pytest.raises(ConfigError):
        KAN(**kwargs)


def test_wrong_shapes_are_config_errors():
    kan = KAN((4, 4))
    with pytest.raises(ConfigError, match="input"):
        kan.forward(np.zeros(3), np.zeros(kan.num_params))
    with pytest.raises(ConfigError, match="theta"):
        kan.forward(np.zeros(4), np.zeros(3))
