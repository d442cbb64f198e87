"""The cubic KAN kernels (k a constant, outputs four at a time, a node's sums side by side) against the
kernels' own general code run with k = 3 as a number: the same operations, so equal bit for bit."""

import numpy as np
from hypothesis import given, settings, strategies as st

from lbkan_fmu import KAN
from lbkan_fmu.networks import kan_backprop as bp
from lbkan_fmu.networks import kan_kernels as kk

cases = st.tuples(
    st.lists(st.integers(1, 9), min_size=2, max_size=4),     # widths: tails of 1-3 outputs and whole blocks of 4
    st.integers(1, 6),
    st.integers(0, 2**31 - 1),
)


def _case(case):
    widths, G, seed = case
    rng = np.random.default_rng(seed)
    kan = KAN(tuple(widths), G, 3, [(-2.0, 2.0)] * (len(widths) - 1))
    ip, fp = kan.packed()
    theta = kan.init_params(rng, -1.0, 1.0)
    # Inside the grid, near its ends (the shifted windows) and outside it (no live basis).
    x = rng.uniform(-3.5, 3.5, widths[0])
    return ip, fp, theta, x, rng.normal(size=widths[-1]), np.zeros(kk.kan_work_size(ip))


@settings(max_examples=60, deadline=None)
@given(cases)
def test_cubic_forward_equals_the_general_code(case):
    ip, fp, theta, x, _, work = _case(case)
    w1, w2 = work.copy(), work.copy()
    o1, o2 = np.zeros(ip[-1]), np.zeros(ip[-1])
    kk.kan_forward(x, theta, ip, fp, w1, o1)           # k = 3: the specialised code
    kk._forward(x, theta, ip, fp, w2, o2, 3)           # k an argument: the general code
    assert np.array_equal(o1, o2) and np.array_equal(w1, w2)


@settings(max_examples=60, deadline=None)
@given(cases, st.booleans())
def test_cubic_backward_equals_the_general_code(case, add):
    ip, fp, theta, x, e, work = _case(case)
    kk.kan_forward(x, theta, ip, fp, work, np.zeros(ip[-1]))
    (t1, w1), (t2, w2) = (theta.copy(), work.copy()), (theta.copy(), work.copy())
    # The public kernels (k = 3: the cubic code) against the general body, compiled with k a number.
    tg1 = bp.kan_backward_add(e, 0.37, t1, ip, fp, w1) if add else bp.kan_backward(e, t1, ip, fp, w1)
    tg2 = bp._backward_any(e, t2, ip, w2, 0.37, add)
    assert tg1 == tg2 and np.array_equal(t1, t2)
    # With the update fused in, the deltas of the first layer's inputs are not formed (nothing reads them).
    first = kk.delta_base(ip) + np.arange(ip[3])
    keep = np.setdiff1d(np.arange(work.size), first) if add else np.arange(work.size)
    assert np.array_equal(w1[keep], w2[keep])
    if add:
        assert np.array_equal(w1[first], work[first])
    if not add:                     # the sparse add after it, specialised and general
        g1, g2 = np.zeros_like(theta), np.zeros_like(theta)
        bp.kan_add_vjp(0.37, g1, ip, fp, w1)
        bp._add_vjp(0.37, g2, ip, w2, 3)
        assert np.array_equal(g1, g2)
