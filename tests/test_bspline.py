"""B-spline bases against scipy.interpolate.BSpline, and their grid properties."""

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.interpolate import BSpline

from lbkan_fmu.networks.bspline import basis, knots

grids = st.tuples(st.integers(1, 8), st.integers(0, 5), st.floats(-10, 5), st.floats(0.5, 10))


def reference(x, lo, hi, G, k):
    """Each basis as scipy's basis element on its k + 2 knots (zero outside its support)."""
    t = knots(lo, hi, G, k)
    B = np.zeros((x.size, G + k))
    dB = np.zeros((x.size, G + k))
    for m in range(G + k):
        be = BSpline.basis_element(t[m:m + k + 2], extrapolate=False)
        B[:, m] = np.nan_to_num(be(x))
        if k > 0:
            dB[:, m] = np.nan_to_num(be.derivative()(x))
    return B, dB


@settings(max_examples=60, deadline=None)
@given(grids, st.integers(0, 2**31 - 1))
def test_basis_and_derivative_match_scipy(grid, seed):
    G, k, lo, width = grid
    hi = lo + width
    h = width / G
    x = np.random.default_rng(seed).uniform(lo - (k + 2) * h, hi + (k + 2) * h, 400)
    B, dB = basis(x, lo, hi, G, k)
    Br, dBr = reference(x, lo, hi, G, k)
    assert np.abs(B - Br).max() < 1e-12
    assert np.abs(dB - dBr).max() < 1e-9 / h


@settings(max_examples=40, deadline=None)
@given(grids)
def test_partition_of_unity_on_the_grid_range(grid):
    G, k, lo, width = grid
    x = np.linspace(lo, lo + width, 1001)        # both ends included
    B, dB = basis(x, lo, lo + width, G, k)
    # Right end included for k >= 1 (the extended bases cover it); a degree-0
    # basis is half-open, [t_m, t_{m+1}), so b itself is outside.
    values = B if k > 0 else B[:-1]
    assert np.abs(values.sum(axis=1) - 1.0).max() < 1e-12
    if k > 0:   # derivatives are one-sided (from the right): the sum is flat on [a, b)
        assert np.abs(dB[:-1].sum(axis=1)).max() < 1e-9 * G / width


def test_at_most_k_plus_one_nonzero_and_zero_outside_extended_grid():
    G, k, lo, hi = 5, 3, -8.0, 8.0
    t = knots(lo, hi, G, k)
    x = np.linspace(t[0] - 5, t[-1] + 5, 5001)
    B, _ = basis(x, lo, hi, G, k)
    assert (np.count_nonzero(B, axis=1) <= k + 1).all()
    outside = (x < t[0]) | (x >= t[-1])
    assert np.all(B[outside] == 0.0)
    assert np.all(B[~outside].sum(axis=1) > 0)
    assert np.isnan(basis(np.array([np.nan]), lo, hi, G, k)[0]).sum() == 0


def test_knots_follow_pykan_extend_grid():
    t = knots(-1.0, 1.0, 5, 3)
    assert t.shape == (5 + 2 * 3 + 1,)
    assert np.allclose(np.diff(t), 0.4)
    assert t[3] == -1.0 and np.isclose(t[-4], 1.0)
