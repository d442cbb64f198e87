"""Issue 27 item 1, the second-order (filtered-error) law: its must-show checks.

- the networks' ``∂Φ̂/∂θ̂`` at a ζ input (len 5n, n outputs) against central differences, all three;
- one controller step against the law written out in NumPy (``τ``, ``θ̂_{k+1}``, ``adapt = false``);
- along a run on an order-2 plant whose B the controller knows (d = 0), the finite-difference ``ṙ``
  equals ``f − Φ̂ − k_r r − e − k_s sgn(r)`` within O(h), and ``W = ½‖e‖² + ½‖r‖²`` follows the
  identity of docs/method.md;
- the double integrator with ``Φ̂ ≡ 0``: the run equals the exact ZOH loop to 1e-12 and the continuous
  ``ë + (α + k_r) ė + (α k_r + 1) e = 0`` within O(h).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.config import scenario as sc
from cosim.run.runner import execute
from lbkan_fmu.controller import LawGains, LyapunovController, SecondOrderLaw
from lbkan_fmu.networks.dnn import DNN
from lbkan_fmu.networks.kan import KAN
from lbkan_fmu.networks.lstm import LSTM
from lbkan_fmu.protocol import check_controller
from tests.numeric import central_fd

N = 2       # positions (inputs)


def network(name: str, w: int = 5):
    """A network of the second-order law: len(ζ) = w·N inputs, N outputs."""
    if name == "kan":
        return KAN((w * N, 6, N), 5, 3, ((-3.0, 3.0), (-2.0, 2.0)))
    if name == "dnn":
        return DNN((w * N, 5, 5, N))
    return LSTM(w * N, 3, N)


def forward(net, zeta, theta, state):
    return net.forward(zeta, theta, state) if isinstance(net, LSTM) else net.forward(zeta, theta)


@pytest.mark.parametrize("name", ["kan", "dnn", "lstm"])
def test_jacobian_at_zeta_vs_central_differences(name):
    net = network(name)
    rng = np.random.default_rng(3)
    zeta = rng.uniform(-2.0, 2.0, 5 * N)
    theta = rng.uniform(-0.4, 0.4, net.num_params)
    state = rng.uniform(-0.5, 0.5, net.state_size) if isinstance(net, LSTM) else None
    jac = net.param_jacobian(zeta, theta, state) if state is not None else net.param_jacobian(zeta, theta)
    assert jac.shape == (N, net.num_params)
    fd = central_fd(lambda th: forward(net, zeta, th, state), theta)
    assert np.max(np.abs(jac - fd)) < 1e-6
    r = rng.normal(size=N)      # the kernel's Φ̂'ᵀ r, what the update uses
    g = net.vjp(zeta, theta, r, state) if state is not None else net.vjp(zeta, theta, r)
    assert np.max(np.abs(g - jac.T @ r)) < 1e-12 * (1 + np.max(np.abs(g)))


def controller(name, w=5, adapt=True, theta0=None, gains=None):
    net = network(name, w)
    theta0 = np.random.default_rng(1).uniform(-0.1, 0.1, net.num_params) if theta0 is None else theta0
    gains = gains or LawGains(k_e=3.0, k_s=0.2, gamma=2.0, theta_bar=50.0, adapt=adapt)
    return LyapunovController(net, 1e-3, theta0, gains, name, SecondOrderLaw((1.5, 0.5), w)), net, theta0


@pytest.mark.parametrize("name", ["kan", "dnn", "lstm"])
@pytest.mark.parametrize("w", [2, 5])
def test_one_step_is_the_law(name, w):
    ctrl, net, theta0 = controller(name, w)
    assert ctrl.order == 2 and ctrl.n == N
    rng = np.random.default_rng(7)
    x, xd, xd_dot = (rng.uniform(-1.5, 1.5, 2 * N) for _ in range(3))
    xd_dot[:N] = xd[N:]
    ctrl.reset()
    tau = ctrl.step(0.0, x, xd, xd_dot).copy()
    alpha, k_r, k_s = np.array([1.5, 0.5]), 3.0, 0.2
    e, ed = x[:N] - xd[:N], x[N:] - xd[N:]
    r = ed + alpha * e
    zeta = np.concatenate([x, xd, xd_dot[N:]])[:w * N]
    state = np.zeros(net.state_size) if isinstance(net, LSTM) else None
    phi = forward(net, zeta, theta0, state)
    assert np.allclose(ctrl.sample.phi_hat, phi, rtol=0, atol=1e-14)
    expected = xd_dot[N:] - alpha * ed - phi - k_r * r - e - k_s * np.sign(r)
    assert np.max(np.abs(tau - expected)) < 1e-13
    assert np.array_equal(ctrl.filtered_error, r)
    jac = net.param_jacobian(zeta, theta0, state) if state is not None else net.param_jacobian(zeta, theta0)
    assert np.max(np.abs(ctrl.get_params() - (theta0 + 1e-3 * 2.0 * jac.T @ r))) < 1e-14


@pytest.mark.parametrize("name", ["kan", "lstm"])
def test_adapt_false_holds_theta_and_the_contract_holds(name):
    ctrl, _, theta0 = controller(name, adapt=False)
    ctrl.reset()
    rng = np.random.default_rng(2)
    for k in range(20):
        ctrl.step(k * 1e-3, rng.uniform(-1, 1, 2 * N), rng.uniform(-1, 1, 2 * N), rng.uniform(-1, 1, 2 * N))
    assert np.array_equal(ctrl.get_params(), theta0)
    check_controller(lambda: controller(name)[0])


def test_adapt_false_first_order():
    kan = KAN((2, 3, 2), 4, 3, ((-3.0, 3.0), (-2.0, 2.0)))
    theta0 = np.random.default_rng(4).uniform(-0.1, 0.1, kan.num_params)
    ctrl = LyapunovController(kan, 1e-3, theta0, LawGains(adapt=False), "lbkan")
    ctrl.reset()
    for k in range(10):
        ctrl.step(k * 1e-3, np.array([0.3, -0.2]), np.zeros(2), np.ones(2))
    assert ctrl.order == 1 and np.array_equal(ctrl.get_params(), theta0)


# A 2-joint order-2 plant q̈ = A21 q + A22 q̇ + B τ (f = A21 q + A22 q̇), B known to the controller.
A21 = [[-2.0, 0.5], [0.3, -1.0]]
A22 = [[-0.4, 0.2], [0.0, -0.3]]
B = [[2.0, 0.5], [0.0, 1.5]]


def mechanical(step: float, duration: float, kind: str = "lbkan", **controller) -> dict:
    a = [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], A21[0] + A22[0], A21[1] + A22[1]]
    b = [[0.0, 0.0], [0.0, 0.0], B[0], B[1]]
    return {"run": {"duration": duration, "step": step, "record_every": 1, "steady_from": 0.0},
            "plant": {"kind": "linear", "order": 2, "a": a, "b": b, "x0": [0.4, -0.3, 0.0, 0.2]},
            "disturbance": {"kind": "none"},
            "reference": {"kind": "sinusoid", "amplitude": [0.5, 0.5], "frequency": [1.0, 1.0]},
            "controller": {"kind": kind, "alpha": [1.5, 2.5], "k_e": 4.0, "k_s": 0.05,
                           "lbkan": {"widths": [4, 5, 2], "grid_ranges": [[-3.0, 3.0], [-2.0, 2.0]],
                                     "gamma": 20.0}, **controller}}


def residuals(step: float, kind: str = "lbkan"):
    """max |ṙ_fd − (f − Φ̂ − k_r r − e − k_s sgn r)| and max |Ẇ_fd − (−α‖e‖² − k_r‖r‖² + rᵀ(f − Φ̂) − k_s‖r‖₁)|
    along a 2-s run at ``step`` (forward differences over one step)."""
    summary, rec, _, _ = execute(sc.from_dict(mechanical(step, 2.0, kind)), 0, kind=kind)
    assert summary["status"] == "truncated" and summary["loop"] == "fused"     # the input map inside the fused loop
    e, r, f, phi = rec.e, rec.r, rec.f, rec.phi_hat
    alpha, k_r, k_s = np.array([1.5, 2.5]), 4.0, 0.05
    rhs = f - phi - k_r * r - e - k_s * np.sign(r)
    r_dot = np.diff(r, axis=0) / step
    w = 0.5 * np.sum(e * e, axis=1) + 0.5 * np.sum(r * r, axis=1)
    w_rhs = (-np.sum(alpha * e * e, axis=1) - k_r * np.sum(r * r, axis=1) + np.sum(r * (f - phi), axis=1)
             - k_s * np.sum(np.abs(r), axis=1))
    assert np.max(np.abs(phi)) > 1e-3        # the network is in the loop (θ̂ adapts from θ̂(0))
    # The bound: a forward difference is off by ½ h r̈(ξ) inside the step (τ held: r smooth there);
    # h max|r̈| with r̈ from second differences leaves a factor 2 for the jumps of r̈ between steps.
    bound_r = step * np.max(np.abs(np.diff(r, 2, axis=0))) / step**2
    bound_w = step * np.max(np.abs(np.diff(w, 2))) / step**2
    res_r, res_w = np.max(np.abs(r_dot - rhs[:-1])), np.max(np.abs(np.diff(w) / step - w_rhs[:-1]))
    assert res_r <= bound_r and res_w <= bound_w
    return res_r, res_w


@pytest.mark.parametrize("kind", ["lbkan", "lblstm"])
def test_filtered_error_follows_the_lyapunov_identity(kind):
    (r1, w1), (r2, w2) = residuals(2e-3, kind), residuals(1e-3, kind)
    # O(h): halving h halves the residual.
    assert 1.7 < r1 / r2 < 2.3 and 1.7 < w1 / w2 < 2.3


DI = {"plant": {"kind": "linear", "order": 2, "a": [[0.0, 1.0], [0.0, 0.0]], "b": [[0.0], [1.0]],
                "x0": [0.3, -0.1]},
      "disturbance": {"kind": "none"},
      "controller": {"alpha": 1.5, "k_e": 4.0, "k_s": 0.0, "adapt": False, "init_low": 0.0, "init_high": 0.0}}


def double_integrator(kind: str, step: float, duration: float = 6.0):
    scen = sc.from_dict({**DI, "run": {"duration": duration, "step": step, "record_every": 1}})
    summary, rec, _, _ = execute(scen, 3, kind=kind)
    assert summary["status"] == "truncated" and np.all(rec.phi_hat == 0.0)
    return summary, rec


def exact_zoh(summary, step: float, n_steps: int, alpha=1.5, k_r=4.0):
    """The loop in closed form: x_{k+1} = A_d x_k + B_d τ_k, τ_k = q̈d − α ė − k_r r − e (Φ̂ = 0, k_s = 0)."""
    a, b, c = (summary["reference"][key][0] for key in "abc")
    ad, bd = np.array([[1.0, step], [0.0, 1.0]]), np.array([step * step / 2, step])
    x, out = np.array([0.3, -0.1]), []
    for k in range(n_steps):
        t = k * step
        qd, qd_dot, qd_ddot = a * np.sin(b * t + c), a * b * np.cos(b * t + c), -a * b * b * np.sin(b * t + c)
        out.append(x.copy())
        e, ed = x[0] - qd, x[1] - qd_dot
        r = ed + alpha * e
        x = ad @ x + bd * (qd_ddot - alpha * ed - k_r * r - e)
    return np.array(out)


@pytest.mark.parametrize("kind", ["lbkan", "lbdnn", "lblstm"])
def test_double_integrator_is_the_exact_zoh_loop(kind):
    step = 1e-3
    summary, rec = double_integrator(kind, step)
    assert np.max(np.abs(rec.x - exact_zoh(summary, step, rec.x.shape[0]))) < 1e-12


def test_double_integrator_error_obeys_the_closed_form_within_o_h():
    """ë + (α + k_r) ė + (α k_r + 1) e = 0 (docs/method.md): the ZOH loop is within O(h) of it — the
    deviation halves with h and stays below 5 h |e(0)| (per second of step: the held input's lag)."""
    errors = []
    for step in (2e-3, 1e-3):
        summary, rec = double_integrator("lbkan", step)
        t, e, ed = rec.t, rec.e[:, 0], rec.x[:, 1] - rec.xd[:, 1]
        alpha, k_r = 1.5, 4.0
        m = np.array([[0.0, 1.0], [-(alpha * k_r + 1.0), -(alpha + k_r)]])
        closed = np.array([(expm(m * tk) @ np.array([e[0], ed[0]]))[0] for tk in t])
        errors.append(np.max(np.abs(e - closed)))
    assert errors[0] < 5.0 * 2e-3 * abs(e[0])
    assert 1.8 < errors[0] / errors[1] < 2.2


def two_joint_identity_b(network_input: str, noise: float = 0.0) -> dict:
    d = mechanical(1e-3, 1.5, "lbkan", network_input=network_input)
    d["plant"]["b"] = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]       # no input map: the fused loop
    d["controller"]["lbkan"] = {"widths": [10 if network_input != "state" else 4, 5, 2],
                                "grid_ranges": [[-3.0, 3.0], [-2.0, 2.0]], "gamma": 20.0}
    d["run"].update(record_every=3, measurement_noise=noise)
    return d


@pytest.mark.parametrize("network_input,noise,kind", [("state", 0.0, "lbkan"), ("state+reference", 0.01, "lbkan"),
                                                      ("state", 0.0, "lblstm"), ("state", 0.0, "lbdnn")])
def test_fused_loop_equals_the_generic_loop(network_input, noise, kind):
    scen = sc.from_dict(two_joint_identity_b(network_input, noise))
    fast, rec_f, _, _ = execute(scen, 5, kind=kind)
    slow, rec_g, _, _ = execute(scen, 5, kind=kind, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")
    for key in ("x", "xd", "u", "e", "r", "phi_hat", "theta_norm"):
        assert np.array_equal(getattr(rec_f, key), getattr(rec_g, key)), key
    assert np.allclose(rec_f.f, rec_g.f, rtol=1e-15, atol=1e-15)
    for key in ("rms_e", "rms_e_ss", "theta_norm_max", "control_effort", "u_variation"):
        assert fast[key] == slow[key], key
    assert fast["rms_f"] == pytest.approx(slow["rms_f"], rel=1e-13)
    assert rec_f.e.shape == (rec_f.x.shape[0], 2) and rec_f.r.shape == rec_f.e.shape
