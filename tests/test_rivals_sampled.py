"""Each linear design in our loop on the built-in linear plant equals python-control's sampled-data loop;
bad designs are one-line errors with exit 2."""

import numpy as np
import pytest

import control

from cosim.cli import main
from cosim.config import scenario as sc
from cosim.run.runner import execute

A_P = np.array([[0.0, 1.0], [-2.0, -0.5]])
B_P = np.array([[2.0, 0.0], [0.5, 1.0]])
H = 1e-3


def _toml(kind, table="", extra_plant=""):
    return (f'[run]\nduration = 4.0\nrecord_every = 1\n[plant]\nkind = "linear"\na = {A_P.tolist()}\n'
            f'b = {B_P.tolist()}\nx0 = [0.5, -0.5]\nd_amp = 0.0\n{extra_plant}[controller]\nkind = "{kind}"\n'
            f'[controller.{kind}]\n{table}')


def _python_control(law, ref, x0, n_steps, B_inv):
    """The same loop in python-control: the plant by c2d(…, zoh), the law as a discrete ss with inputs
    (x, xd, ẋd, 1) and output u = B⁻¹ v, closed by interconnect, simulated by forced_response."""
    n = 2
    P = control.c2d(control.ss(A_P, B_P, np.eye(n), np.zeros((n, n))), H, "zoh")
    P = control.ss(P.A, P.B, P.C, P.D, H, inputs=["u0", "u1"], outputs=["x0", "x1"], name="P")
    assert law.D.shape[0] == 1 or np.allclose(law.D, law.D[0])     # a fixed law on this LTI plant
    D, C, G = law.D[0], law.C, law.G
    A_f, b0 = law.A_f[0], law.b0[0]
    model = law.feedforward == "model"
    # v = ff − D (x − xd) − C z, ff = ẋd or G (ẋd − A_f xd − b0)
    Dx, Dr = -D, D - (G @ A_f if model else 0)
    Drd = G if model else np.eye(n)
    D1 = -(G @ b0)[:, None] if model else np.zeros((n, 1))
    nz = law.nz
    Kc = control.ss(law.A if nz else np.zeros((0, 0)), np.hstack([law.B, -law.B, np.zeros((nz, n + 1))]),
                    B_inv @ -C, B_inv @ np.hstack([Dx, Dr, Drd, D1]), H,
                    inputs=["x0", "x1", "r0", "r1", "rd0", "rd1", "one"], outputs=["u0", "u1"], name="K")
    sys = control.interconnect([P, Kc], inplist=["r0", "r1", "rd0", "rd1", "one"],
                               outlist=["x0", "x1", "u0", "u1"])
    t = np.arange(n_steps) * H
    xd = ref["offset"] + ref["a"][:, None] * np.sin(np.outer(ref["b"], t) + ref["c"][:, None])
    xd_dot = (ref["a"] * ref["b"])[:, None] * np.cos(np.outer(ref["b"], t) + ref["c"][:, None])
    U = np.vstack([xd, xd_dot, np.ones((1, n_steps))])
    out = control.forced_response(sys, t, U, X0=np.concatenate([x0, law.z0]))
    return out.outputs[:n].T, out.outputs[n:].T


@pytest.mark.parametrize("kind,table", [
    ("lqr", 'feedforward = "model"\n'),
    ("lqi", "q_i = [2.0]\n"),
    ("pid", "bandwidth = 3.0\nkd = [0.05]\nn_filter = 80.0\n"),
    ("place", 'poles = [-2.0, -3.0]\nfeedforward = "model"\n'),
    ("gain_scheduled", "points = 3\n"),
])
def test_our_loop_equals_the_python_control_sampled_data_loop(tmp_path, kind, table):
    p = tmp_path / "s.toml"
    p.write_text(_toml(kind, table))
    scen = sc.load(p)
    summary, rec, outcome, s = execute(scen, 0)
    assert outcome.status == "truncated"
    law = s.controller.inner.law
    ref = {"a": np.array(summary["reference"]["a"]), "b": np.array(summary["reference"]["b"]),
           "c": np.array(summary["reference"]["c"]), "offset": scen.reference.offset}
    x_ref, u_ref = _python_control(law, ref, np.array([0.5, -0.5]), scen.run.n_steps, np.linalg.inv(B_P))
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
