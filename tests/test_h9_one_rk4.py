"""One RK4 (issue 30, point 4): the three callers of :mod:`plants.rk4` step as the code they replaced did, bit for bit.

The references are the replaced code written plainly here: the built-in
plant's stages (``(f + u) + d`` slopes, ``x + a k`` points, ``x += h/6 (k1 +
2 k2 + 2 k3 + k4)``), the model-exchange solver's ``out=`` ufunc chain, and,
for the compiled model-exchange step, the same chain (the compiled step had
the Python solver's arithmetic).  And the stage code is in one module only.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from plants import rk4
from plants.four_state import PlantParams, advance, advance_lanes, drift, scratch
from plants.fmu.step_kernels import solver_step
from tests.fmu_plant_helpers import four_state

REPO = Path(__file__).resolve().parents[1]
D_AMP, D_FREQ = 0.1, 0.5


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def old_builtin(t, h, x, u, integrator, n_sub):
    """The built-in plant's step before plants.rk4 (plants/four_state.py at 1271fa2), element by element."""
    x = [float(v) for v in x]
    u = [float(v) for v in u]
    n = len(x)

    def f_of(y):
        out = np.empty(4)
        drift(np.array(y), out)
        return [float(v) for v in out]

    def d(t):
        return D_AMP * math.cos(D_FREQ * t)

    hs = h / n_sub
    for s in range(n_sub):
        ts = t + s * hs
        f = f_of(x)
        k1 = [f[j] + u[j] + d(ts) for j in range(n)]
        if integrator == "euler":
            x = [x[j] + hs * k1[j] for j in range(n)]
            continue
        d_mid = D_AMP * math.cos(D_FREQ * (ts + hs / 2))
        xs = [x[j] + hs / 2 * k1[j] for j in range(n)]
        k2 = [a + u[j] + d_mid for j, a in enumerate(f_of(xs))]
        xs = [x[j] + hs / 2 * k2[j] for j in range(n)]
        k3 = [a + u[j] + d_mid for j, a in enumerate(f_of(xs))]
        xs = [x[j] + hs * k3[j] for j in range(n)]
        k4 = [a + u[j] + d(ts + hs) for j, a in enumerate(f_of(xs))]
        x = [x[j] + hs / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]) for j in range(n)]
    return np.array(x)


@pytest.mark.parametrize("integrator,n_sub", [("rk4", 1), ("rk4", 3), ("euler", 2)])
def test_the_builtin_plant_steps_as_before(integrator, n_sub):
    rng = np.random.default_rng(7)
    code = {"euler": 0, "rk4": 1}[integrator]
    work, pt = scratch(1)
    for _ in range(20):
        x, u = rng.uniform(-2, 2, 4), rng.uniform(-3, 3, 4)
        t, h = float(rng.uniform(0, 50)), float(rng.choice([0.01, 0.005, 0.1]))
        expected = old_builtin(t, h, x, u, integrator, n_sub)
        got = x.copy()
        advance(t, h, got, u, D_AMP, D_FREQ, code, n_sub, work, pt)
        assert bits(got) == bits(expected)


def test_the_builtin_plant_lanes_step_as_before():
    rng = np.random.default_rng(8)
    C = 5
    x, u = rng.uniform(-2, 2, (4, C)), rng.uniform(-3, 3, (4, C))
    t, h = 1.25, 0.01
    pp = PlantParams(D_AMP, D_FREQ, 1, 2)
    f = np.empty((4, C))
    for c in range(C):
        out = np.empty(4)
        drift(np.ascontiguousarray(x[:, c]), out)
        f[:, c] = out
    work, pt = scratch(C)
    got = x.copy()
    advance_lanes(t, h, got, u, f, pp, work, pt)
    for c in range(C):
        assert bits(got[:, c]) == bits(old_builtin(t, h, x[:, c], u[:, c], "rk4", 2))


def old_me_substep(me, integrator):
    """The model-exchange solver step before plants.rk4 (plants/fmu/model_exchange.py at 1271fa2), verbatim."""
    ops, nx = me.ops, me.nx
    c, v = me._c, me.v
    x_c, xs_c, k1_c, k2_c, k3_c, k4_c = (c[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
    x, xs, k1, k2, k3, k4 = (v[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
    tmp, acc = np.empty(nx), np.empty(nx)
    mul, add = np.multiply, np.add

    def rhs(t, state_c, k_c):
        assert ops.set_time(t) == 0 and ops.set_states(state_c, nx) == 0 and ops.get_derivatives(k_c, nx) == 0

    def euler(ts, hs):
        rhs(ts, x_c, k1_c)
        mul(k1, hs, out=tmp)
        add(x, tmp, out=x)

    def rk4_step(ts, hs):
        half = hs / 2
        rhs(ts, x_c, k1_c)
        add(x, mul(k1, half, out=tmp), out=xs)
        rhs(ts + half, xs_c, k2_c)
        add(x, mul(k2, half, out=tmp), out=xs)
        rhs(ts + half, xs_c, k3_c)
        add(x, mul(k3, hs, out=tmp), out=xs)
        rhs(ts + hs, xs_c, k4_c)
        add(k1, mul(k2, 2.0, out=acc), out=acc)
        add(acc, mul(k3, 2.0, out=tmp), out=acc)
        add(acc, k4, out=acc)
        add(x, mul(acc, hs / 6, out=acc), out=x)

    return rk4_step if integrator == "rk4" else euler


@njit
def _compiled_solver_step(p, ts, hs, warn, irep, frep):
    return solver_step(p, ts, hs, warn, irep, frep)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_the_model_exchange_steps_python_and_compiled_step_as_before(fmu_dir, name, integrator):
    plant = four_state(fmu_dir, name, kind="me", integrator=integrator)
    try:
        plant.reset(np.array([1.0, -2.0, 0.5, 3.0]))
        h = 0.01
        plant.step(0.0, h, np.array([0.3, -0.2, 0.1, 0.4]))     # the inputs are set, and held from here
        me = plant.solver
        compiled = plant.kernel_plan()
        warn, irep, frep = np.zeros((64, 2)), np.zeros(8, np.int64), np.zeros(4)
        old, x = old_me_substep(me, integrator), me.v["x"]
        assert compiled.plan.x.ctypes.data == x.ctypes.data     # the compiled step works on the same state
        for k in range(1, 30):
            t = k * h
            start = x.copy()
            me.substep(t, h)
            python = x.copy()
            x[:] = start
            assert _compiled_solver_step(compiled.plan, t, h, warn, irep, frep) == 0
            fast = x.copy()
            x[:] = start
            old(t, h)
            assert bits(python) == bits(x) and bits(fast) == bits(x), k
            assert not np.array_equal(start, x)
    finally:
        plant.close()


def test_the_shared_step_compiled_and_interpreted_agree_with_the_tableau():
    """rk4_stepper and rk4_python on one derivative: the same bits, and those of the classical formula."""

    @njit
    def lin(ctx, j, t, xs, k):
        for i in range(xs.shape[0]):
            k[i] = ctx[i] * xs[i] + math.sin(t)
        return 0

    step_c = rk4.rk4_stepper(lin)

    @njit
    def run(a, t, h, x, k1):
        xs, k2, k3, k4 = np.empty_like(x), np.empty_like(x), np.empty_like(x), np.empty_like(x)
        return step_c(a, t, h, x, xs, k1, k2, k3, k4)

    step_py = rk4.rk4_python(lin.py_func)
    a, x0 = np.array([-1.0, 0.5, 2.0]), np.array([0.3, -1.1, 0.7])
    t, h = 0.4, 0.05
    k1 = a * x0 + math.sin(t)
    xc, xp = x0.copy(), x0.copy()
    assert run(a, t, h, xc, k1) == 0
    assert step_py(a, t, h, xp, np.empty(3), k1, np.empty(3), np.empty(3), np.empty(3)) == 0
    s = [a * x0 + math.sin(t)]
    s.append(a * (x0 + s[0] * (h / 2)) + math.sin(t + h / 2))
    s.append(a * (x0 + s[1] * (h / 2)) + math.sin(t + h / 2))
    s.append(a * (x0 + s[2] * h) + math.sin(t + h))
    expected = x0 + (((s[0] + s[1] * 2.0) + s[2] * 2.0) + s[3]) * (h / 6)
    assert bits(xc) == bits(expected) and bits(xp) == bits(expected)


def test_a_stage_that_fails_stops_the_step_and_leaves_x():
    calls = []

    def failing(ctx, j, t, xs, k):
        calls.append(j)
        return 1 if j == 2 else 0

    x = np.array([1.0, 2.0])
    step = rk4.rk4_python(failing)
    assert step(None, 0.0, 0.1, x, np.empty(2), np.ones(2), np.empty(2), np.empty(2), np.empty(2)) == 1
    assert calls == [1, 2] and x.tolist() == [1.0, 2.0]


#: Stage code: an element of a stage's slope, the 1/6 weight, ufunc arithmetic on a slope.
STAGE_CODE = re.compile(r"\bk[1-4]\s*\[|/\s*6(?![\d.])|\b(?:mul|add|multiply)\(\s*k[1-4]\b"
                        r"|\*\s*k[1-4]\b|\bk[1-4]\s*[*+]")


def test_the_stage_code_is_in_one_module():
    """RK4's stages are written in plants/rk4.py only (the FMUs' C sources have their own: a binary on its own)."""
    found = {}
    for pkg in ("lbkan_fmu", "plants", "cosim", "fmus"):
        for path in sorted((REPO / pkg).rglob("*.py")):
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if STAGE_CODE.search(line.split("#")[0]):
                    found.setdefault(path.relative_to(REPO).as_posix(), []).append(n)
    assert set(found) == {"plants/rk4.py"}, found
