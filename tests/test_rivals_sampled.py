"""Each linear design in our loop equals python-control's sampled-data loop, on the built-in linear plant
and on the Reference FMU StateSpace (FMI 3.0) with the same A, B: through ``interface = "me"`` (our
RK4) against ``c2d(…, h, "zoh")``, through ``"cs"`` (forward Euler inside at its FIXED_SOLVER_STEP =
1e-3 = h) against ``c2d(…, h, "euler")``; bad designs are one-line errors with exit 2.

StateSpace is the shipped FMU rebuilt from its own sources with two defects fixed
(tests/statespace_build.py): its structural ``n = m = r = 2`` are refused by the shipped binary, and
its ``x0`` is ignored (x(0) is always 0), which the designs' finite-difference model needs honoured
(the shipped FMU's n = 3 defaults would do without the structural values, not without ``x0``).
"""

import numpy as np
import pytest

import control

from cosim.cli import main
from cosim.config import scenario as sc
from cosim.run.runner import execute
from tests.statespace_build import REFERENCE, fixed_statespace, needs_rebuild

A_P = np.array([[0.0, 1.0], [-2.0, -0.5]])
B_P = np.array([[2.0, 0.0], [0.5, 1.0]])
H = 1e-3


def _toml(kind, table="", extra_plant=""):
    return (f'[run]\nduration = 4.0\nrecord_every = 1\n[plant]\nkind = "linear"\na = {A_P.tolist()}\n'
            f'b = {B_P.tolist()}\nx0 = [0.5, -0.5]\nd_amp = 0.0\n{extra_plant}[controller]\nkind = "{kind}"\n'
            f'[controller.{kind}]\n{table}')


def _statespace_toml(kind, table, interface):
    """StateSpace with n = m = r = 2, A = A_P, B = B_P, C = I, D = 0 (y = x), seen through u = B⁻¹ v."""
    eye, zero = np.eye(2).tolist(), np.zeros((2, 2)).tolist()
    return (f'[run]\nduration = 4.0\nstep = {H}\nrecord_every = 1\n[plant]\nkind = "fmu"\n'
            f'fmu = "fmi3/StateSpace.fmu"\ninterface = "{interface}"\ninputs = ["u"]\nstates = ["y"]\n'
            f'x0_parameters = ["x0"]\nx0 = [0.5, -0.5]\ninput_matrix = {B_P.tolist()}\n'
            f'[plant.start_values]\nm = 2\nn = 2\nr = 2\nA = {A_P.tolist()}\nB = {B_P.tolist()}\n'
            f'C = {eye}\nD = {zero}\n[controller]\nkind = "{kind}"\n[controller.{kind}]\n{table}')


def _scheduled_law(law, B_inv):
    """A gain-scheduled law (no controller state) as a discrete python-control system with the same
    inputs: ``D``, ``A_f``, ``b0`` interpolated piecewise linearly in ``s = xd[schedule_index]`` over
    ``s_grid``, held beyond the ends (np.interp; the form's rule, lbkan_fmu/linear/form.py)."""
    n, N, model = 2, law.D.shape[0], law.feedforward == "model"
    at = lambda M, s: np.array([np.interp(s, law.s_grid, col) for col in M.reshape(N, -1).T]).reshape(M.shape[1:])

    def out(t, z, w, params):
        x, xd, xd_dot = w[:n], w[n:2 * n], w[2 * n:3 * n]
        s = xd[law.schedule_index]
        ff = law.G @ (xd_dot - at(law.A_f, s) @ xd - at(law.b0, s)) if model else xd_dot
        return B_inv @ (ff - at(law.D, s) @ (x - xd))

    return control.nlsys(None, out, inputs=["x0", "x1", "r0", "r1", "rd0", "rd1", "one"], outputs=["u0", "u1"],
                         dt=H, name="K")


def _python_control(law, ref, x0, n_steps, B_inv, method="zoh"):
    """The same loop in python-control: the plant by c2d(…, method), the law as a discrete ss with inputs
    (x, xd, ẋd, 1) and output u = B⁻¹ v (a discrete nlsys when its gains are scheduled), closed by
    interconnect, simulated by forced_response (input_output_response for a scheduled law)."""
    n = 2
    P = control.c2d(control.ss(A_P, B_P, np.eye(n), np.zeros((n, n))), H, method)
    P = control.ss(P.A, P.B, P.C, P.D, H, inputs=["u0", "u1"], outputs=["x0", "x1"], name="P")
    t = np.arange(n_steps) * H
    xd = ref["offset"] + ref["a"][:, None] * np.sin(np.outer(ref["b"], t) + ref["c"][:, None])
    xd_dot = (ref["a"] * ref["b"])[:, None] * np.cos(np.outer(ref["b"], t) + ref["c"][:, None])
    U = np.vstack([xd, xd_dot, np.ones((1, n_steps))])
    inplist, outlist = ["r0", "r1", "rd0", "rd1", "one"], ["x0", "x1", "u0", "u1"]
    if law.D.shape[0] > 1:
        # on an LTI plant the points' gains differ only by the design model's rounding (the FMU's
        # finite differences): still a time-varying law, stepped as such
        assert law.nz == 0
        sys = control.interconnect([P, _scheduled_law(law, B_inv)], inplist=inplist, outlist=outlist)
        out = control.input_output_response(sys, t, U, X0=x0)
        return out.outputs[:n].T, out.outputs[n:].T
    D, C, G = law.D[0], law.C, law.G
    A_f, b0 = law.A_f[0], law.b0[0]
    model = law.feedforward == "model"
    # v = ff − D (x − xd) − C z, ff = ẋd or G (ẋd − A_f xd − b0)
    Dx, Dr = -D, D - (G @ A_f if model else 0)
    Drd = G if model else np.eye(n)
    D1 = -(G @ b0)[:, None] if model else np.zeros((n, 1))
    nz = law.nz
    Kc = control.ss(law.A if nz else np.zeros((0, 0)), np.hstack([law.B, -law.B, np.zeros((nz, n + 1))]),
                    B_inv @ -C, B_inv @ np.hstack([Dx, Dr, Drd, D1]), H, inputs=["x0", "x1"] + inplist,
                    outputs=["u0", "u1"], name="K")
    sys = control.interconnect([P, Kc], inplist=inplist, outlist=outlist)
    out = control.forced_response(sys, t, U, X0=np.concatenate([x0, law.z0]))
    return out.outputs[:n].T, out.outputs[n:].T


@pytest.fixture(scope="module")
def statespace_dir(tmp_path_factory):
    """The folder holding the rebuilt ``fmi3/StateSpace.fmu`` (built once for the module)."""
    return fixed_statespace(tmp_path_factory.mktemp("statespace"))


_FMU = (REFERENCE.skipif(), needs_rebuild)
PLANTS = [pytest.param("linear", id="linear"), pytest.param("me", id="statespace-me", marks=_FMU),
          pytest.param("cs", id="statespace-cs", marks=_FMU)]


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("kind,table", [
    ("lqr", 'feedforward = "model"\n'),
    ("lqi", "q_i = [2.0]\n"),
    ("pid", "bandwidth = 3.0\nkd = [0.05]\nn_filter = 80.0\n"),
    ("place", 'poles = [-2.0, -3.0]\nfeedforward = "model"\n'),
    ("gain_scheduled", "points = 3\n"),
    ("hinf", "bandwidth = 5.0\nshift = 0.0\n"),
])
def test_our_loop_equals_the_python_control_sampled_data_loop(tmp_path, request, kind, table, plant):
    p = tmp_path / "s.toml"
    if plant == "linear":
        p.write_text(_toml(kind, table))
        scen = sc.load(p)
    else:
        p.write_text(_statespace_toml(kind, table, plant))
        scen = sc.load(p, fmu_dir=request.getfixturevalue("statespace_dir"))
    summary, rec, outcome, s = execute(scen, 0)
    assert outcome.status == "truncated"
    law = s.controller.inner.law
    ref = {"a": np.array(summary["reference"]["a"]), "b": np.array(summary["reference"]["b"]),
           "c": np.array(summary["reference"]["c"]), "offset": scen.reference.offset}
    # StateSpace's co-simulation: one forward-Euler step of its 1e-3 inside each step h = 1e-3
    method = "euler" if plant == "cs" else "zoh"
    x_ref, u_ref = _python_control(law, ref, np.array([0.5, -0.5]), scen.run.n_steps, np.linalg.inv(B_P), method)
    assert np.max(np.abs(rec.x - x_ref)) <= 1e-9 * np.max(np.abs(x_ref))
    assert np.max(np.abs(rec.u - u_ref)) <= 1e-9 * np.max(np.abs(u_ref))
    assert len(summary["margins"]["gain_margin"]) == 2


def _cli_error(tmp_path, capsys, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    code = main(["run", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    return code, err


def test_pid_gains_of_the_wrong_size(tmp_path, capsys):
    code, err = _cli_error(tmp_path, capsys, _toml("pid", "kp = [1.0, 2.0, 3.0]\nki = [1.0]\n"))
    assert code == 2 and len(err.splitlines()) == 1
    assert "controller.pid.kp: expected 1 or 2 values (one per channel), got 3" in err


def test_poles_that_cannot_be_placed(tmp_path, capsys):
    # the linear plant's B is invertible (every real pole set can be placed on it): the count is what the
    # CLI can get wrong; a mode no input reaches is refused by the design (below)
    code, err = _cli_error(tmp_path, capsys, _toml("place", "poles = [-2.0, -3.0, -4.0]\n"))
    assert code == 2 and len(err.splitlines()) == 1
    assert "controller.place.poles: expected 2 poles (one per state), got 3" in err


def test_an_uncontrollable_mode_cannot_be_placed():
    """B of rank 1 in v: the mode it does not reach keeps its eigenvalue, so the poles are refused."""
    from lbkan_fmu.errors import ConfigError
    from lbkan_fmu.linear import rival_designs as rivals

    A, B = np.diag([-1.0, 2.0]), np.array([[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ConfigError, match=r"^place\.poles: the poles \[-2\.0, -3\.0\] cannot be placed"):
        rivals.place(A, B, np.zeros(2), np.zeros(2), H, [-2.0, -3.0])
