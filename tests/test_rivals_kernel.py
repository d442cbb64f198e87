"""The linear rivals' compiled kernel against the numpy step, the compiled LQR against the generic loop, margins."""

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from lbkan_fmu.actuation import Actuation
from lbkan_fmu.control_step import control_step, control_step_actuated
from lbkan_fmu.linear import rival_designs as rivals
from lbkan_fmu.linear.form import LinearLaw
from lbkan_fmu.linear.margins import channel_margins
from lbkan_fmu.linear.shell import LawController
from lbkan_fmu.protocol import check_controller

H = 1e-3


def _law(anti_windup, rng, n=3, nz=4, N=3):
    """A law with every part in use: controller states, a three-point schedule, the model feedforward, G ≠ I."""
    return LinearLaw(D=0.3 * rng.normal(size=(N, n, n)), A=0.9 * np.eye(nz) + 0.01 * rng.normal(size=(nz, nz)),
                     B=0.1 * rng.normal(size=(nz, n)), C=0.3 * rng.normal(size=(n, nz)), K_aw=rng.normal(size=(nz, n)),
                     integrator_channel=np.array([0, 1, 2, -1]), anti_windup=anti_windup, feedforward="model",
                     A_f=0.3 * rng.normal(size=(N, n, n)), b0=0.3 * rng.normal(size=(N, n)), G=np.eye(n) + 0.1 * rng.normal(size=(n, n)),
                     s_grid=np.array([-0.5, 0.0, 0.7]), schedule_index=1, h=H, name="test")


ACTUATIONS = {
    "none": dict(u_min=(-1.0,), u_max=(1.0,)),
    "diag": dict(input_scale=(2.0, 0.5, -1.0), input_offset=(0.1, 0.0, -0.2), u_min=(-2.0,), u_max=(2.5,)),
    "full": dict(input_matrix=((2.0, 0.3, 0.0), (0.1, 1.0, 0.2), (0.0, -0.4, 1.5)), u_min=(-1.0,), u_max=(1.0,)),
}


@pytest.mark.parametrize("anti_windup", ["none", "freeze", "back-calculation"])
@pytest.mark.parametrize("mapping", sorted(ACTUATIONS))
def test_compiled_step_equals_the_numpy_step(anti_windup, mapping):
    rng = np.random.default_rng(7)
    law = _law(anti_windup, rng)
    act = Actuation(3, **ACTUATIONS[mapping]).params
    py, cc = LawController(law), LawController(law)
    py.reset()
    cc.reset()
    k = cc.kernel_arrays()
    n = 3
    e, v, u_py, u_cc = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    cl_py, cl_cc = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    cn_py, cn_cc = np.zeros(n + 1, np.int64), np.zeros(n + 1, np.int64)
    clipped_any = 0
    for step in range(300):
        x, xd, xd_dot = 0.5 * rng.normal(size=n), rng.uniform(-1, 1, size=n), 0.5 * rng.normal(size=n)
        v_py = py.step_actuated(step * H, x, xd, xd_dot, act, u_py, cl_py, cn_py).copy()
        control_step_actuated(k.kind, x, xd, xd_dot, k.theta, k.state, k.ip, k.fp, k.work, k.g, e, k.gains, H, v,
                              k.phi, k.ranges, act, u_cc, cl_cc, cn_cc)
        np.testing.assert_allclose(v, v_py, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(u_cc, u_py, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(cl_cc, cl_py)
        np.testing.assert_allclose(k.state, py.z, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(k.phi, py.phi_hat, rtol=1e-12, atol=1e-12)
        clipped_any += bool(cl_py.any())
    np.testing.assert_array_equal(cn_cc, cn_py)
    assert 10 < clipped_any < 290            # both regimes visited


def test_unactuated_compiled_step_and_the_schedule_ends():
    rng = np.random.default_rng(3)
    law = _law("freeze", rng)
    py, cc = LawController(law), LawController(law)
    py.reset()
    cc.reset()
    k = cc.kernel_arrays()
    e, u = np.zeros(3), np.zeros(3)
    for s in (-2.0, -0.5, -0.2, 0.0, 0.35, 0.7, 3.0):       # below, on, between and beyond the points
        x, xd, xd_dot = rng.normal(size=3), np.array([0.3, s, -0.1]), rng.normal(size=3)
        u_py = py.step(0.0, x, xd, xd_dot).copy()
        control_step(k.kind, x, xd, xd_dot, k.theta, k.state, k.ip, k.fp, k.work, k.g, e, k.gains, H, u, k.phi,
                     k.ranges)
        np.testing.assert_allclose(u, u_py, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(k.state, py.z, rtol=1e-12, atol=1e-12)
    # the schedule's closed form at a point between two: D(s) e with D linear in s
    one = LinearLaw.static(np.eye(2), "s", H)
    two = LinearLaw(D=np.array([np.eye(2), 3 * np.eye(2)]), A=np.zeros((0, 0)), B=np.zeros((0, 2)),
                    C=np.zeros((2, 0)), K_aw=np.zeros((0, 2)), integrator_channel=np.zeros(0, np.int64),
                    anti_windup="none", feedforward="xd_dot", A_f=np.zeros((2, 2, 2)), b0=np.zeros((2, 2)),
                    G=np.eye(2), s_grid=np.array([0.0, 1.0]), schedule_index=0, h=H, name="s")
    for law, s, gain in ((one, 0.25, 1.0), (two, 0.25, 1.5), (two, -1.0, 1.0), (two, 2.0, 3.0)):
        c = LawController(law)
        c.reset()
        np.testing.assert_allclose(c.step(0.0, np.array([s + 1.0, 1.0]), np.array([s, 0.0]), np.zeros(2)),
                                   [-gain, -gain], rtol=1e-15)


@pytest.mark.parametrize("design", ["lqi", "pid", "place"])
def test_contract(design):
    A, B = np.array([[0.0, 1.0], [-2.0, -0.5]]), np.eye(2)
    f0, x0 = np.zeros(2), np.zeros(2)
    make = {"lqi": lambda: rivals.lqi(A, B, f0, x0, H, 1.0, 0.01, 1.0),
            "pid": lambda: rivals.pid(A, B, f0, x0, H, *rivals.pid_gains(A, B, 2.0, 1.0, np.zeros(2)), 100.0),
            "place": lambda: rivals.place(A, B, f0, x0, H, rivals.bandwidth_poles(2, 3.0))}[design]
    check_controller(lambda: LawController(make()))


@pytest.mark.parametrize("kind", ["lqr", "lqi", "pid", "place", "gain_scheduled"])
def test_compiled_loop_equals_the_generic_loop(kind):
    scen = sc.Scenario().replace(run__duration=3.0, run__record_every=1, controller__kind=kind)
    fast, rf, of, _ = execute(scen, 0)
    slow, rs, os_, _ = execute(scen, 0, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic") and of.status == os_.status == "truncated"
    for key in ("x", "u", "e"):
        a, b = getattr(rf, key), getattr(rs, key)
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), key
    assert fast["margins"] == slow["margins"] and len(fast["margins"]["phase_margin"]) == 4


def _sweep_margins(A, B, law, i, n_grid=200_000):
    """Gain and phase margin of L_i by a dense numpy sweep of L_i(jω), written apart from the package:
    L_i = e_iᵀ (I + T S)⁻¹ T e_i with T = K(s) P(s), S = I − e_i e_iᵀ (the other channels closed), the
    controller's integrators 1/s and derivative filters N/(s + N) read off the law's ZOH form."""
    import scipy.optimize

    n, h = A.shape[0], law.h
    nz = law.nz
    # each controller state is an integrator (A_z = 1, B_z = h) or a first-order filter (A_z = a = e^{−Nh})
    poles = [0.0 if law.A[r, r] == 1.0 else np.log(law.A[r, r]) / h for r in range(nz)]
    # ż = e from z ← z + h e; ẋ_f = N (e − x_f) from x_f ← a x_f + (1 − a) e
    Bc = np.array([law.B[r] / h if p == 0.0 else law.B[r] * -p / (1 - law.A[r, r]) for r, p in enumerate(poles)])
    S = np.eye(n)
    S[i, i] = 0.0

    def L(w):
        s = 1j * w
        P = np.linalg.solve(s * np.eye(n) - A, B)
        K = law.D[0] + (law.C @ np.diag([1.0 / (s - p) for p in poles]) @ Bc if nz else 0)
        T = K @ P
        return (np.linalg.solve(np.eye(n) + T @ S, T))[i, i]

    w = np.geomspace(1e-4, 1e5, n_grid)
    Lw = np.array([L(x) for x in w])
    gms, pms = [], []
    ph = np.angle(-Lw)
    for j in np.flatnonzero(np.diff(np.sign(ph))):
        if abs(ph[j] - ph[j + 1]) < np.pi and Lw[j].real < 0:
            wc = scipy.optimize.brentq(lambda x: np.angle(-L(x)), w[j], w[j + 1], xtol=1e-14)
            gms.append(1.0 / abs(L(wc)))
    mag = np.abs(Lw) - 1
    for j in np.flatnonzero(np.diff(np.sign(mag))):
        wc = scipy.optimize.brentq(lambda x: abs(L(x)) - 1, w[j], w[j + 1], xtol=1e-14)
        pms.append(np.remainder(np.angle(L(wc), deg=True), 360.0) - 180.0)
    gm = min(gms, key=lambda g: abs(np.log(g))) if gms else None
    pm = min(pms, key=abs) if pms else None
    return gm, pm


@pytest.mark.parametrize("design", ["lqr", "lqi", "pid", "place"])
def test_margins_equal_a_numpy_frequency_sweep(design):
    A, B = np.array([[0.0, 1.0], [-2.0, -0.5]]), np.diag([1.0, 0.5])
    f0, x0 = np.zeros(2), np.zeros(2)
    from lbkan_fmu.linear.design import design_lqr

    law = {"lqr": lambda: LinearLaw.static(design_lqr(A, B, 1.0, 0.1), "lqr", H),
           "lqi": lambda: rivals.lqi(A, B, f0, x0, H, 1.0, 0.1, 1.0),
           "pid": lambda: rivals.pid(A, B, f0, x0, H, np.array([3.0, 2.0]), np.array([2.0, 1.0]),
                                     np.array([0.1, 0.05]), 50.0),
           "place": lambda: rivals.place(A, B, f0, x0, H, [-2.0, -3.0])}[design]()
    m = channel_margins(A, B, law)
    for i in range(2):
        gm, pm = _sweep_margins(A, B, law, i)
        for ours, ref in ((m["gain_margin"][i], gm), (m["phase_margin"][i], pm)):
            assert (ours is None) == (ref is None)
            if ref is not None:
                assert abs(ours - ref) <= 1e-3 * abs(ref), (design, i, ours, ref)
    assert any(p is not None for p in m["phase_margin"])
