"""The screening functions (:mod:`lbkan_fmu.screen_math`) within their stated ulp bounds of glibc's.

Each over its domain on a dense grid, random points (uniform and log-uniform in magnitude), and the
edges: the domain's ends, zeros, tiny and subnormal inputs, and the doubles nearest the multiples of
π/2 (where the range reduction cancels).  The bounds are the module's :data:`ULP_BOUND`; a kernel a
few ulp worse fails here.
"""

import math

import numpy as np
import pytest

from lbkan_fmu import screen_math as sm

REF = {"exp": np.exp, "sin": np.sin, "cos": np.cos, "tanh": np.tanh}


def ulps(approx, ref):
    """|approx − ref| in ulp of ref (the spacing at |ref|; at 0 the smallest subnormal)."""
    return np.abs(approx - ref) / np.spacing(np.abs(ref))


def points(name):
    lo, hi = sm.DOMAINS[name]
    lo, hi = max(lo, -40.0 if name == "tanh" else lo), min(hi, 40.0 if name == "tanh" else hi)
    rng = np.random.default_rng(31)
    mags = 10.0 ** rng.uniform(-300, np.log10(hi), 100_000)
    edges = np.array([lo, hi, np.nextafter(lo, 0), np.nextafter(hi, 0), 0.0, -0.0, 5e-324, -5e-324, 2.2e-308,
                      1e-300, 1e-17, -1e-17, 0.5, -0.5, 1.0, -1.0, 2.0, sm._HALF_LN2 / 2,
                      np.nextafter(sm._HALF_LN2 / 2, 0), np.nextafter(sm._HALF_LN2 / 2, 1), math.log(2) / 2])
    grids = [np.linspace(lo, hi, 400_001), np.linspace(-10, 10, 200_001), np.linspace(-1e-3, 1e-3, 20_001)]
    return np.concatenate(grids + [rng.uniform(lo, hi, 200_000), mags, -mags, edges])


@pytest.mark.parametrize("name", sorted(sm.CODES))
def test_within_the_stated_ulp_bound_over_the_domain(name):
    x = points(name)
    err = ulps(sm.evaluate(name, x), REF[name](x))
    worst = int(np.argmax(err))
    assert err[worst] <= sm.ULP_BOUND[name], (name, x[worst], err[worst])


@pytest.mark.parametrize("name", ["sin", "cos"])
def test_sin_cos_near_the_multiples_of_half_pi(name):
    k = np.arange(1, 600_001, dtype=float)
    near = k * (np.pi / 2)
    x = np.concatenate([near, np.nextafter(near, 0), np.nextafter(near, np.inf), -near])
    x = x[np.abs(x) <= sm.DOMAINS[name][1]]
    err = ulps(sm.evaluate(name, x), REF[name](x))
    assert err.max() <= sm.ULP_BOUND[name], (x[np.argmax(err)], err.max())


def test_outside_the_domains_and_non_finite_inputs():
    out = {n: sm.evaluate(n, np.array([np.nan, np.inf, -np.inf, 1e4, -1e4])) for n in sm.CODES}
    assert all(np.isnan(v[0]) for v in out.values())                       # NaN passes every clamp
    assert out["exp"][1] == sm.evaluate("exp", np.array([708.0]))[0] and out["exp"][4] < 1e-307   # clamped
    assert out["tanh"][1:3].tolist() == [1.0, -1.0] and out["tanh"][3:].tolist() == [1.0, -1.0]
    assert np.isnan(out["sin"][1]) and np.isnan(out["cos"][2])              # as glibc: sin(±inf) is NaN


def test_the_loops_over_lanes_compile_to_simd_code():
    sm.evaluate("exp", np.zeros(4))
    assert sm.vectorised()
