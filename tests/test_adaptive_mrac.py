"""MRAC (issue 26 point 3, lbkan_fmu/mrac.py): the kernel against an independent NumPy statement of the law,
the controller contract, the Lyapunov function on a linear plant whose A the controller does not know,
the model following on the paper plant, the bad inputs, the compiled loops against the generic one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from cosim import cli
from cosim.config import scenario as sc
from cosim.loop.master import simulate
from lbkan_fmu import mrac, registry
from lbkan_fmu.actuation import Actuation
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.protocol import check_controller

MRAC = next(k.name for k in registry.KINDS if k.role == registry.ADAPTIVE)


class LinearPlant:
    """``ẋ = A x + B u`` stepped exactly with ``u`` held (the matrix exponential): the test's own plant."""

    def __init__(self, A, B, h):
        n = A.shape[0]
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n], M[:n, n:] = A, B
        E = expm(M * h)
        self.A, self.Ad, self.Bd, self.h = A, E[:n, :n], E[:n, n:], h
        self.input_names = tuple(f"u{i}" for i in range(n))
        self.output_names = tuple(f"x{i}" for i in range(n))

    def reset(self, x0=None):
        self.x = np.array(x0, dtype=float)
        return self.x.copy()

    def step(self, t, h, u):
        assert h == self.h
        self.x = self.Ad @ self.x + self.Bd @ u
        return self.x.copy()

    def drift(self, y):
        return self.A @ y

    def close(self):
        pass


def multisine(t):
    """Two sinusoids per channel (persistently exciting for the two-state plant), and the derivative."""
    w = np.array([[1.0, 2.3], [0.7, 3.1]])
    xd = np.array([np.sin(w[0, 0] * t) + 0.5 * np.sin(w[0, 1] * t), np.cos(w[1, 0] * t) + 0.5 * np.sin(w[1, 1] * t)])
    xd_dot = np.array([w[0, 0] * np.cos(w[0, 0] * t) + 0.5 * w[0, 1] * np.cos(w[0, 1] * t),
                       -w[1, 0] * np.sin(w[1, 0] * t) + 0.5 * w[1, 1] * np.cos(w[1, 1] * t)])
    return xd, xd_dot


class LyapunovObserver:
    """``V_k = e_kᵀ P e_k + Σ_i ‖Θ_k,i − Θ*_i‖² / γ_i`` (rows i of the stacked gains) at every sample ``k ≥ 1``.

    At the master's call for step k the controller has already advanced ``xm`` and ``Θ`` to k + 1, so they
    are kept until the plant's ``x_{k+1}`` arrives at the next call.
    """

    def __init__(self, ctrl, law, A):
        self.ctrl, self.P, self.star, self.w = ctrl, law.p, law.ideal_gains(A), 1.0 / law.row_gains()
        self.V, self.kept = [], None

    def observe(self, k, t, x, xd, u, sample):
        if self.kept is not None:
            xm, Th = self.kept
            e, D = x - xm, Th - self.star
            self.V.append(e @ self.P @ e + np.sum(self.w[:, None] * D * D))
        self.kept = (self.ctrl.xm.copy(), self.ctrl.gains.copy())

    def finish(self, steps, status):
        pass


A_TRUE = np.array([[1.0, 2.0], [-1.0, 0.5]])          # unstable (eigenvalues 0.75 ± 1.39j), unknown to MRAC
B_TRUE = np.array([[2.0, 0.5], [0.0, 1.0]])


def lyapunov_run(h, b=B_TRUE, seconds=40.0):
    law = mrac.design(2, rate=2.0, b=b, gammas=(5.0, 5.0, 5.0), theta_bar=1e3)
    ctrl = mrac.MRACController(law, h)
    obs = LyapunovObserver(ctrl, law, A_TRUE)
    out = simulate(LinearPlant(A_TRUE, B_TRUE, h), ctrl, multisine, 0.0, h, round(seconds / h), [obs],
                   x0=np.array([0.5, -0.3]))
    return out, np.array(obs.V)


@pytest.mark.parametrize("h", [1e-3, 4e-3])
def test_lyapunov_function_with_the_ideal_gains_does_not_increase(h):
    # Continuous time: V̇ = −eᵀQe.  Sampled (Euler step of Θ, exact plant and reference model with the inputs
    # held) each step adds O(h²) terms, h²⟨τ, Γ⁻¹τ⟩ among them: the per-step tolerance is 5 h² V(0),
    # the same statement at both steps (measured: at most 1.9 h² V(0), in the first steps where e ≈ 0).
    out, V = lyapunov_run(h)
    assert out.status == "truncated"
    rises = np.diff(V)
    assert rises.max() <= 5 * h * h * V[0], (rises.max(), V[0])
    assert V[-1] < 0.4 * V[0]          # and it does decrease: the adaptation works on the unknown A


def test_the_lyapunov_check_fails_for_a_design_with_the_wrong_input_direction():
    # The negative control of the test above: B's sign wrong in the design, V grows well past the tolerance.
    h = 1e-3
    _, V = lyapunov_run(h, b=-B_TRUE, seconds=5.0)
    assert np.diff(V).max() > 100 * 5 * h * h * V[0]


def _random_samples(n, steps, seed=1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(steps, 3, n))


@pytest.mark.parametrize("regressor", ["state_bias", "bias", "none"])
def test_the_kernel_equals_the_numpy_statement_of_the_law_inside_and_on_the_ball(regressor):
    law = mrac.design(3, rate=4.0, gammas=(3.0, 2.0, 5.0), theta_bar=2.0, regressor=regressor,
                      b=np.array([[1.0, 0.2, 0.0], [0.0, 2.0, 0.0], [0.3, 0.0, 1.5]]), q=[1.0, 2.0, 3.0])
    h = 1e-2
    ctrl = mrac.MRACController(law, h)
    ctrl.reset()
    Th, xm, on_ball = np.zeros((law.rows, 3)), None, 0
    for x, xd, xd_dot in _random_samples(3, 300):
        xm = x.copy() if xm is None else xm
        v, Th, xm, em, phi = mrac.reference_step(law, h, Th, xm, x, xd, xd_dot)
        u = ctrl.step(0.0, x, xd, xd_dot)
        np.testing.assert_allclose(u, v, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ctrl.gains, Th, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ctrl.xm, xm, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ctrl.phi_hat, phi, rtol=0, atol=1e-12)
        on_ball += np.linalg.norm(Th) >= 2.0 - 1e-9
    assert on_ball > 50                 # the projection was exercised
    assert ctrl.theta_norm <= 2.0 + 1e-12


def test_the_reference_model_step_is_exact_for_a_held_input():
    law = mrac.design(2, am=[[-1.0, 2.0], [-2.0, -1.0]], bm=[[1.0, 0.0], [0.5, 2.0]])
    Phi, Gam = law.reference_model_step(0.3)
    xm, r = np.array([1.0, -0.5]), np.array([0.2, 0.7])
    # ẋ = Am x + Bm r with r constant: x(t) = x* + e^{Am t}(x0 − x*), x* = −Am⁻¹ Bm r.
    xs = -np.linalg.solve(law.am, law.bm @ r)
    np.testing.assert_allclose(Phi @ xm + Gam @ r, xs + expm(law.am * 0.3) @ (xm - xs), rtol=1e-13, atol=1e-14)


def test_it_meets_the_controller_contract():
    law = mrac.design(4)
    check_controller(lambda: mrac.MRACController(law, 1e-3))


def test_a_clipped_channel_keeps_its_column_of_gains_under_freeze():
    law = mrac.design(2, rate=3.0, gammas=(4.0, 4.0, 4.0))
    h = 1e-2
    act = Actuation(2, u_min=(-1e9, -0.05), u_max=(1e9, 0.05)).params
    ctrl = mrac.MRACController(law, h)
    ctrl.reset()
    u, clipped, counts = np.zeros(2), np.zeros(2, np.bool_), np.zeros(3, np.int64)
    xm, frozen = None, 0
    for x, xd, xd_dot in _random_samples(2, 100, seed=3):
        xm = x.copy() if xm is None else xm
        before = ctrl.gains.copy()
        v, Th_free, xm, _, _ = mrac.reference_step(law, h, before, xm, x, xd, xd_dot)
        ctrl.step_actuated(0.0, x, xd, xd_dot, act, u, clipped, counts)
        assert clipped[1] == (abs(v[1]) > 0.05) and not clipped[0]
        np.testing.assert_allclose(u, [v[0], np.clip(v[1], -0.05, 0.05)], atol=1e-12)
        np.testing.assert_allclose(ctrl.gains[:, 0], Th_free[:, 0], atol=1e-12)   # the free channel adapts
        if clipped[1]:
            frozen += 1
            np.testing.assert_array_equal(ctrl.gains[:, 1], before[:, 1])
        else:
            np.testing.assert_allclose(ctrl.gains[:, 1], Th_free[:, 1], atol=1e-12)
        np.testing.assert_allclose(ctrl.xm, xm, atol=1e-12)
    assert 10 < frozen < 90 and counts[1] == frozen


def paper(**mrac_table):
    return sc.Scenario().replace(run__duration=30.0, controller__kind=MRAC, controller__mrac=mrac_table)


def test_on_the_paper_plant_x_follows_the_reference_model():
    from cosim.run.runner import execute

    summary, _, _, _ = execute(paper(), 0)
    assert summary["status"] == "truncated" and summary["controller"] == MRAC
    assert summary["rms_em_ss"] <= 0.1, summary["rms_em_ss"]           # measured 0.043 (t ≥ 10 s of 30 s)
    assert summary["rms_e_ss"] <= 0.1                                    # xm → xd, so x → xd too
    assert np.isfinite(summary["rms_f_ss"])                              # Φ̂ = Am x − B(Kxᵀx + θᵀφ) is recorded


def test_the_fused_loop_equals_the_generic_one():
    from cosim.loop.fused import fused_unfit
    from cosim.run.runner import execute

    s = paper().replace(run__duration=3.0, run__steady_from=1.0)
    fused, rec_f, _, st = execute(s, 0)
    assert fused["loop"] == "fused", fused_unfit(st.plant, st.controller, st.reference, [rec_f])
    generic, rec_g, _, _ = execute(s, 0, fast=False)
    for key in ("rms_e", "rms_f", "rms_em", "rms_em_ss", "theta_norm_final"):
        assert fused[key] == generic[key], key
    for key in ("x", "u", "e", "phi_hat"):
        np.testing.assert_array_equal(rec_f.arrays()[key], rec_g.arrays()[key])


@pytest.mark.parametrize("table, fragment", [
    ({"am": [[1.0, 0.0], [0.0, -1.0]]}, "controller.mrac.am: must be Hurwitz (every eigenvalue with a negative "
                                        "real part), got eigenvalues 1, -1"),
    ({"am": [[-1.0, 0.0], [0.0, -1.0]]}, "controller.mrac.am: expected a 4x4 matrix (one row and column per state), got shape (2, 2)"),
    ({"gammas": [1.0, 0.0, 1.0]}, "controller.mrac.gammas: expected 3 numbers > 0"),
    ({"regressor": "cubic"}, "controller.mrac.regressor: expected one of 'state_bias', 'bias', 'none'"),
])
def test_bad_mrac_tables_are_one_line_exit_2(tmp_path, capsys, table, fragment):
    import tomli_w

    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps({"run": {"duration": 0.01}, "controller": {"kind": MRAC, "mrac": table}}))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out")])
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("lbkan-fmu: warning:")]
    assert code == 2 and len(err) == 1 and fragment in err[0], err


def test_a_non_hurwitz_am_given_directly_is_refused():
    with pytest.raises(ConfigError, match=r"mrac: am: must be Hurwitz .* got eigenvalues 0.5\+2j, 0.5-2j"):
        mrac.design(2, am=[[0.5, 2.0], [-2.0, 0.5]])


def test_lyapunov_function_on_the_built_in_linear_plant():
    # The same statement on [plant] kind = "linear" (RK4, 10 substeps: the plant's step is exact to ~1e-13),
    # through the run's composition root: the input map u = B⁻¹ v makes the controller's B the identity.
    from cosim.run.build import setup

    h = 1e-3
    s = sc.Scenario().replace(
        run={"duration": 20.0, "step": h},
        plant={"kind": "linear", "a": A_TRUE.tolist(), "b": B_TRUE.tolist(), "x0": [0.5, -0.3], "d_amp": 0.0,
               "n_substeps": 10},
        controller={"kind": MRAC, "mrac": {"rate": 2.0, "gammas": [5.0, 5.0, 5.0], "theta_bar": 1e3}})
    run = setup(s, 0)
    ctrl = run.controller.inner                      # behind the input map
    np.testing.assert_array_equal(ctrl.design.b, np.eye(2))
    obs = LyapunovObserver(ctrl, ctrl.design, A_TRUE)         # in v-space: ẋ = A x + v
    out = simulate(run.plant, run.controller, run.reference, 0.0, h, s.run.n_steps, [obs], x0=run.x0)
    V = np.array(obs.V)
    assert out.status == "truncated"
    assert np.diff(V).max() <= 5 * h * h * V[0], (np.diff(V).max(), V[0])
    assert V[-1] < 0.8 * V[0]
