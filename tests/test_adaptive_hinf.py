"""H∞ (issue 26 point 2, lbkan_fmu/linear/hinf.py): mixed sensitivity by control.mixsyn on the linearisation,
the shift rule for poles on the imaginary axis, the refusals, and our loop against python-control's
sampled-data loop."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest
import tomli_w
from scipy.linalg import expm

from cosim import cli
from cosim.config import scenario as sc
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.hinf import design_hinf, hinf_law, residualize
from tests.linear_helpers import linearize_builtin

pytestmark = pytest.mark.filterwarnings("ignore::FutureWarning")     # python-control's augw calls connect()

HINF = "hinf"
H = 1e-3
#: A linear plant with an unstable pair of poles (0.75 ± 1.39j) and a full input matrix.
A_LIN = np.array([[1.0, 2.0], [-1.0, 0.5]])
B_LIN = np.array([[2.0, 0.5], [0.0, 1.0]])


def sampled_spectral_radius(A, B, law, h):
    """ρ of the sampled loop built by hand: the plant by ZOH (scipy's expm), ``v = −(D e + C z)``,
    ``z ← A_k z + B_k e`` with ``e = x`` (xd = 0): state ``[x; z]``."""
    n, nz = A.shape[0], law.nz
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    Phi, Gam = E[:n, :n], E[:n, n:]
    top = np.hstack([Phi - Gam @ law.D[0], -Gam @ law.C])
    bottom = np.hstack([law.B, law.A])
    return np.max(np.abs(np.linalg.eigvals(np.vstack([top, bottom])))) if nz else None


def test_the_design_stabilises_the_paper_plant_linearisation_on_the_shifted_model():
    A, B, _ = linearize_builtin()
    assert np.sum(np.abs(np.linalg.eigvals(A)) < 1e-2) == 2          # the two poles at the origin (0, 0, 2, 4)
    law = hinf_law(A, B, H)
    assert law.name == HINF and law.nz >= 4 and law.h == H
    rho = sampled_spectral_radius(A, B, law, H)
    assert rho < 1 - 1e-6, rho
    # and the continuous loop of the unshifted model, built by hand from K(s) (u = K(xd − x)), its mode
    # at −1.4e10 rad/s residualised (with it in, eigvals of the loop lose the digits that decide)
    K, gamma = design_hinf(A, B, 10.0, 2.0, 0.1, 0.01, fast=1e5)
    Acl = np.block([[A - B @ K.D, B @ K.C], [-K.B, K.A]])
    assert np.max(np.linalg.eigvals(Acl).real) < 0 and np.isfinite(gamma)


def test_the_design_stabilises_a_linear_plant_and_meets_its_sensitivity_bound():
    law = hinf_law(A_LIN, B_LIN, H, bandwidth=5.0, margin=2.0, effort=0.1, shift=0.0)
    assert sampled_spectral_radius(A_LIN, B_LIN, law, H) < 1
    K, gamma = design_hinf(A_LIN, B_LIN, 5.0, 2.0, 0.1, 0.0)
    # ‖W1 S‖∞ ≤ γ: at every frequency σ̄(S(jω)) ≤ γ / |W1(jω)| (a sweep, S = (I + G K)⁻¹ by numpy).
    M = 2.0
    for w in np.logspace(-3, 4, 400):
        s = 1j * w
        G = np.linalg.solve(s * np.eye(2) - A_LIN, B_LIN)
        Kjw = K.C @ np.linalg.solve(s * np.eye(K.nstates) - K.A, K.B) + K.D
        S = np.linalg.inv(np.eye(2) + G @ Kjw)
        w1 = abs((s / M + 5.0) / (s + 5.0 * 1e-3))
        assert np.linalg.norm(S, 2) <= gamma / w1 * (1 + 1e-6) + 1e-9, w


def test_residualising_the_fast_mode_keeps_the_frequency_response():
    A, B, _ = linearize_builtin()
    K, _ = design_hinf(A, B, 10.0, 2.0, 0.1, 0.01)
    fast = np.abs(np.linalg.eigvals(K.A)) > 1e5
    assert fast.sum() == 1                                       # one mode near 1e10 rad/s
    Kr = residualize(K, 1e5)
    assert Kr.nstates == K.nstates - 1 and np.max(np.abs(np.linalg.eigvals(Kr.A))) < 1e3
    for w in np.logspace(-1, 3, 30):                             # far below the fast mode: the same controller
        Kw, Krw = K(1j * w), Kr(1j * w)
        assert np.max(np.abs(Kw - Krw)) <= 1e-3 * np.max(np.abs(Kw)), w


def test_without_slycot_the_design_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "slycot", None)          # `import slycot` raises ImportError
    A, B, _ = linearize_builtin()
    with pytest.raises(ConfigError) as exc:
        hinf_law(A, B, H)
    assert str(exc.value) == ("hinf needs slycot (the SLICOT routines of control.mixsyn), which is not installed: "
                              "pip install 'lbkan-fmu[robust]'")


def test_without_a_shift_a_double_integrator_has_no_solution():
    with pytest.raises(ConfigError, match=r"^hinf: mixsyn found no stabilising solution for bandwidth 10, margin 2, "
                                          r"shift 0 \(slycot: The matrix A-j\*omega\*I B1 C2 D21 had not full row "
                                          r"rank .*\)$"):
        design_hinf(np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(2), 10.0, 2.0, 0.1, shift=0.0)
    K, _ = design_hinf(np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(2), 10.0, 2.0, 0.1, shift=0.01)
    assert K.nstates == 4


def test_a_design_that_does_not_stabilise_the_unshifted_linearisation_is_refused():
    # The paper linearisation's poles at the origin are ±0.0022 (finite differences): without the shift
    # mixsyn returns a controller, which leaves one of them unstable.
    A, B, _ = linearize_builtin()
    with pytest.raises(ConfigError, match=r"^hinf: the controller designed on A - 0 I does not stabilise the "
                                          r"unshifted linearisation \(closed-loop pole with real part [0-9.e-]+\)"):
        design_hinf(A, B, 10.0, 2.0, 0.1, shift=0.0)


def _cli_error(tmp_path, capsys, table, plant=None):
    path = tmp_path / "s.toml"
    data = {"run": {"duration": 0.01}, "controller": {"kind": HINF, HINF: table}}
    if plant:
        data["plant"] = plant
    path.write_text(tomli_w.dumps(data))
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out")])
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("lbkan-fmu: warning:")]
    assert code == 2 and len(err) == 1, (code, err)
    return err[0]


def test_bad_hinf_input_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    assert "controller.hinf.margin: expected a number > 1 (the peak of |S|), got 0.5" in \
        _cli_error(tmp_path, capsys, {"margin": 0.5})
    double_integrator = {"kind": "linear", "a": [[0.0, 1.0], [0.0, 0.0]], "b": [[1.0, 0.0], [0.0, 1.0]]}
    assert "controller.hinf: mixsyn found no stabilising solution for bandwidth 10, margin 2, shift 0 (slycot: " in \
        _cli_error(tmp_path, capsys, {"shift": 0.0}, double_integrator)
    monkeypatch.setitem(sys.modules, "slycot", None)
    assert _cli_error(tmp_path, capsys, {}).endswith(": controller.hinf: hinf needs slycot (the SLICOT routines of "
                                                     "control.mixsyn), which is not installed: pip install "
                                                     "'lbkan-fmu[robust]'")


def test_our_loop_equals_python_controls_sampled_data_loop():
    # The built-in linear plant (RK4, 10 substeps) through the run; python-control: the plant by
    # c2d(·, h, "zoh") in v (the input map u = B⁻¹ v makes its input matrix I), the controller in the
    # discrete form the loop steps, closed by interconnect, simulated by input_output_response on the
    # sampled reference (xd, ẋd).
    import control

    from cosim.run.runner import execute

    s = sc.Scenario().replace(
        run={"duration": 5.0, "step": H, "record_every": 1},
        plant={"kind": "linear", "a": A_LIN.tolist(), "b": B_LIN.tolist(), "x0": [0.3, -0.2], "d_amp": 0.0,
               "n_substeps": 10},
        controller={"kind": HINF, HINF: {"bandwidth": 5.0, "shift": 0.0}})
    summary, rec, _, st = execute(s, 0)
    assert summary["status"] == "truncated"
    law = st.controller.inner.law if hasattr(st.controller, "inner") else st.controller.law
    arrays = rec.arrays()
    t, x, u, xd = arrays["t"], arrays["x"], arrays["u"], arrays["xd"]
    xd_dot = np.array([st.reference(tk)[1].copy() for tk in t])      # (the reference reuses its arrays)
    n = 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant = control.c2d(control.ss(A_LIN, np.eye(n), np.eye(n), np.zeros((n, n))), H, "zoh")
        plant = control.ss(plant.A, plant.B, plant.C, plant.D, H, inputs=[f"v{i}" for i in range(n)],
                           outputs=[f"x{i}" for i in range(n)], name="plant")
        # controller: inputs x, xd, ẋd; state z; output v = ẋd − (D (x − xd) + C z), z ← A z + B (x − xd)
        Bc = np.hstack([law.B, -law.B, np.zeros((law.nz, n))])
        Dc = np.hstack([-law.D[0], law.D[0], np.eye(n)])
        ctrl = control.ss(law.A, Bc, -law.C, Dc, H, inputs=[f"x{i}" for i in range(n)] + [f"xd{i}" for i in range(n)]
                          + [f"xdd{i}" for i in range(n)], outputs=[f"v{i}" for i in range(n)], name="ctrl")
        loop = control.interconnect([plant, ctrl], inplist=[f"xd{i}" for i in range(n)] + [f"xdd{i}" for i in range(n)],
                                    outlist=[f"x{i}" for i in range(n)] + [f"v{i}" for i in range(n)])
        # the loop's state order: the plant's then the controller's
        X0 = np.concatenate([x[0], law.z0])
        resp = control.input_output_response(loop, np.arange(len(t)) * H, np.vstack([xd.T, xd_dot.T]), X0)
    x_pc, v_pc = resp.outputs[:n].T, resp.outputs[n:].T
    u_pc = v_pc @ np.linalg.inv(B_LIN).T                 # the input map u = B⁻¹ v
    assert np.max(np.abs(x - x_pc)) / np.max(np.abs(x)) <= 1e-9
    assert np.max(np.abs(u - u_pc)) / np.max(np.abs(u)) <= 1e-9
