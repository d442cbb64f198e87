"""The batched KAN step against the per-sample ``lb_step``, lane by lane, bit for bit.

The search's blocks (``tests/test_search_batch.py``) hold the batched kernels to the serial loop in
the paper scenario; here the lanes of one block are spread on purpose over every kind of knot span
a node input can fall in — the interior, the ends of the extended grid (where a lane's window is cut
and the cubic values come from the recursion), off the grid (no basis) — for cubic and other
spline orders, on and off the projection ball.
"""

import numpy as np
from hypothesis import given, settings, strategies as st

from lbkan_fmu import KAN
from lbkan_fmu.lyapunov import arena_size, arena_views, lb_step
from lbkan_fmu.networks.base import KIND_KAN
from lbkan_fmu.networks.bspline import _recursion, cubic_recursion
from lbkan_fmu.networks.kan_batch import KB_VEC, kan_batch_arrays, kan_batch_lb_step
from lbkan_fmu.networks.kan_batch_norm import kan_batch_norm_sync

STEPS = 4
cases = st.tuples(
    st.integers(1, 4),                  # n: plant states (first and last width)
    st.lists(st.integers(1, 7), min_size=0, max_size=2),
    st.integers(1, 6),                  # G
    st.sampled_from([3, 3, 1, 2]),      # k, cubic twice as often
    st.sampled_from([1e3, 0.8]),        # θ̄: far away, or below most ‖θ̂(0)‖ (the exact redo)
    st.integers(1, 40),                 # lanes
    st.integers(0, 2**31 - 1),
)


def _per_sample(kan, theta, xs, xd, xd_dot, gains, h):
    """``lb_step`` from ``theta`` over the states ``xs`` (STEPS, n): ``(phi, u)`` of every step and the last ``θ̂``."""
    ip, fp = kan.packed()
    p, n = theta.size, xs.shape[1]
    arena = np.zeros(arena_size(p, kan.work().size))
    th, g, work = arena_views(arena, p)
    th[:] = theta
    ranges = np.empty((2, kan.n_nodes))
    ranges[0], ranges[1] = np.inf, -np.inf
    e, u, phi = np.empty(n), np.empty(n), np.empty(n)
    out = []
    for x in xs:
        lb_step(KIND_KAN, x, xd, xd_dot, th, np.zeros(0), ip, fp, work, g, e, gains, h, u, phi, ranges)
        out.append((phi.copy(), u.copy()))
    return out, th.copy()


@settings(max_examples=40, deadline=None)
@given(cases)
def test_batched_step_is_the_per_sample_step_on_every_span(case):
    n, hidden, G, k, theta_bar, C, seed = case
    rng = np.random.default_rng(seed)
    widths = (n, *hidden, n)
    kan = KAN(widths, G, k, [(-2.0, 2.0)] * (len(widths) - 1))
    ip, fp = kan.packed()
    # Large parameters spread the hidden node inputs over the whole extended grid and past it; the
    # states reach past the first layer's grid (±2, extended to ±2(1 + 3/G)).
    thetas = kan.init_params(rng, -1.0, 1.0)[None, :] * rng.uniform(0.2, 3.0, (C, 1))
    thetas = thetas * rng.choice([-1.0, 1.0], size=thetas.shape)
    xs = rng.uniform(-9.0, 9.0, (STEPS, n, C)) * rng.choice([0.1, 0.5, 1.0], size=(STEPS, 1, C))
    xd, xd_dot = rng.normal(size=n), rng.normal(size=n)
    gains, h = np.array([1.5, 0.1, 2.0, theta_bar]), 0.01

    kb = kan_batch_arrays(ip, C)
    thT = thetas.T.copy()                   # (a view for one lane: the batch would step thetas too)
    e, u, phi = np.empty((n, C)), np.empty((n, C)), np.empty((n, C))
    kan_batch_norm_sync(thT, kb[KB_VEC])
    got = []
    for s in range(STEPS):
        kan_batch_lb_step(np.ascontiguousarray(xs[s]), xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi)
        got.append((phi.copy(), u.copy()))
    for c in range(C):
        # a C-contiguous copy of lane c's states (the same values): lb_step gets the rows the loops hand it,
        # not strided views, which numba would compile lb_step and every forward pass for once more
        want, theta = _per_sample(kan, thetas[c], np.ascontiguousarray(xs[:, :, c]), xd, xd_dot, gains, h)
        for s in range(STEPS):
            assert np.array_equal(got[s][0][:, c], want[s][0]), (c, s, "phi")
            assert np.array_equal(got[s][1][:, c], want[s][1]), (c, s, "u")
        assert np.array_equal(thT[:, c], theta), (c, "theta")


@settings(max_examples=30, deadline=None)
@given(st.floats(0.01, 100.0), st.integers(0, 2**31 - 1))
def test_cubic_recursion_is_the_general_recursion_at_k_3(h, seed):
    """``cubic_recursion`` (the batch's SIMD end spans and ``local_basis``'s) against the general triangle."""
    s = np.random.default_rng(seed).uniform(0.0, 1.0, 200)
    s[:3] = 0.0, 0.5, np.nextafter(1.0, 0.0)
    buf = np.empty(8)
    for v in s:
        _recursion(v, h, 3, buf, 0)
        assert np.array_equal(np.array(cubic_recursion(v, h)), buf), v
