"""The built-in linear plant ``[plant] kind = "linear"``: contract, closed forms, config errors, a CLI run."""

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.cli import main
from cosim.config import scenario as sc
from lbkan_fmu.errors import ConfigError
from plants import LinearPlant, check_plant

A = np.array([[0.0, 1.0, 0.0], [-2.0, -0.3, 0.5], [0.1, 0.0, -1.0]])
B = np.array([[1.0, 0.2, 0.0], [0.0, 2.0, 0.0], [0.3, 0.0, 1.5]])


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_conformance(integrator):
    check_plant(LinearPlant(A, B, x0=(1.0, -2.0, 0.5), integrator=integrator))


def _taylor(M, order):
    """``Σ_{j ≤ order} M^j / j!``: RK4 (order 4) and Euler (order 1) applied to ``ẋ = A x`` exactly."""
    out, term = np.eye(len(M)), np.eye(len(M))
    for j in range(1, order + 1):
        term = term @ M / j
        out = out + term
    return out


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("rk4", 4)])
def test_free_step_is_the_taylor_polynomial_of_the_matrix_exponential(integrator, order):
    """u = 0, d = 0: one step is x ← T_p(A h) x (p the order), which differs from expm(A h) by O(h^{p+1})."""
    x0 = np.array([0.4, -0.7, 1.1])
    errors = []
    for h in (0.1, 0.05):
        plant = LinearPlant(A, B, x0=x0, integrator=integrator, d_amp=0.0)
        plant.reset()
        x = plant.step(0.0, h, np.zeros(3)).copy()
        np.testing.assert_allclose(x, _taylor(A * h, order) @ x0, rtol=1e-14, atol=1e-15)
        errors.append(np.max(np.abs(x - expm(A * h) @ x0)))
    assert errors[0] / errors[1] == pytest.approx(2 ** (order + 1), rel=0.1)


def test_substeps_and_rk4_converge_to_the_forced_closed_form():
    """Scalar ẋ = a x + b u + d cos(w t): the known solution, RK4 with substeps to ~h⁴."""
    a, b, u, d, w, T = -0.8, 2.0, 0.3, 0.25, 1.7, 1.0

    def exact(t, x0):
        # x = e^{at} x0 + b u (e^{at} − 1)/a + d ∫ e^{a(t−s)} cos(w s) ds
        forced = d * (w * math.sin(w * t) - a * math.cos(w * t) + a * math.exp(a * t)) / (a * a + w * w)
        return math.exp(a * t) * x0 + b * u * (math.exp(a * t) - 1) / a + forced

    errs = []
    for sub in (5, 10):
        plant = LinearPlant([[a]], [[b]], x0=[0.6], integrator="rk4", n_substeps=sub, d_amp=d, d_freq=w)
        plant.reset()
        x = plant.step(0.0, T, np.array([u]))[0]
        errs.append(abs(x - exact(T, 0.6)))
    assert errs[1] < 1e-7 and errs[0] / errs[1] == pytest.approx(16, rel=0.15)


def test_drift_is_a_x():
    plant = LinearPlant(A, B)
    x = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(plant.drift(x), A @ x, rtol=1e-15)


def _linear_toml(a="[[0.0, 1.0], [-2.0, -0.5]]", b="[[2.0, 0.0], [0.0, 1.0]]", extra=""):
    return f'[run]\nduration = 2.0\n[plant]\nkind = "linear"\na = {a}\nb = {b}\nx0 = [0.5, -0.5]\n{extra}'


def test_scenario_defaults_the_input_map_to_b_inverse(tmp_path):
    p = tmp_path / "lin.toml"
    p.write_text(_linear_toml())
    s = sc.load(p)
    assert s.plant.n == 2 and s.plant.n_u == 2
    act = s.plant.actuation()
    np.testing.assert_allclose(act.params.binv, np.linalg.inv([[2.0, 0.0], [0.0, 1.0]]))
    p.write_text(_linear_toml(extra="input_scale = [1.0, 1.0]\n"))
    assert sc.load(p).plant.actuation().identity is False
    np.testing.assert_allclose(sc.load(p).plant.actuation().params.scale, [1.0, 1.0])
    p.write_text(_linear_toml(b="[[1.0, 0.0], [0.0, 1.0]]"))
    assert sc.load(p).plant.actuation().identity          # B = I: no map at all


@pytest.mark.parametrize("a,b,fragment", [
    ("[[0.0, 1.0], [-2.0]]", "[[1.0, 0.0], [0.0, 1.0]]", "plant.a: expected a square matrix"),
    ("[[0.0, 1.0], [-2.0, -0.5]]", "[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]", "plant.b: expected a 2x2 matrix"),
    ("[[0.0, 1.0], [-2.0, -0.5]]", "[[1.0, 2.0], [2.0, 4.0]]", "plant.b: expected an invertible matrix"),
    ("[[0.0, 1.0], [-2.0, nan]]", "[[1.0, 0.0], [0.0, 1.0]]", "plant.a: expected a finite number"),
])
def test_bad_matrices_are_one_line_errors(tmp_path, a, b, fragment):
    p = tmp_path / "bad.toml"
    p.write_text(_linear_toml(a, b))
    with pytest.raises(ConfigError) as exc:
        sc.load(p)
    assert fragment in str(exc.value) and "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_bad_matrix_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(_linear_toml(b="[[1.0, 2.0], [2.0, 4.0]]"))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "plant.b: expected an invertible matrix" in err and len(err.splitlines()) == 1


def test_run_through_the_cli_with_lqr(tmp_path):
    """A run on the linear plant without disturbance: the LQR designed on the drift A x with the model
    feedforward, through u = B⁻¹ v, makes ė = (A − K) e up to the zero-order hold's O(h) (h = 1e-3)."""
    p = tmp_path / "lin.toml"
    extra = 'd_amp = 0.0\n[controller]\nkind = "lqr"\n[controller.lqr]\nfeedforward = "model"\n'
    p.write_text(_linear_toml(extra=extra).replace("duration = 2.0", "duration = 20.0"))
    out = tmp_path / "r"
    assert main(["run", str(p), "--seed", "1", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "truncated" and summary["steps"] == 20000
    data = np.load(out / "timeseries.npz")
    assert data["x"].shape[1] == 2
    late = data["t"] >= 10.0
    assert np.max(np.abs(data["e"][:10])) > 0.1 and np.max(np.abs(data["e"][late])) < 1e-4
    # The recorded input is u = B⁻¹ v: B u = v = ẋd − A xd − K e, so B u + A xd → ẋd.
    xd, u = data["xd"][late], data["u"][late]
    xd_dot = np.gradient(xd, data["t"][late], axis=0)
    np.testing.assert_allclose(u @ np.array([[2.0, 0.0], [0.0, 1.0]]).T + xd @ np.array([[0.0, 1.0], [-2.0, -0.5]]).T,
                               xd_dot, atol=1e-3)
