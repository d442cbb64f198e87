"""The Lb-KAN's screening end of a step near the ball: one pass instead of the exact redo (issue 31).

The exact batched step redoes a lane near the ball ``‖θ̂‖ = θ̄`` with ``lb_step``'s own kernels
(:func:`lbkan_fmu.networks.kan_batch_norm.kan_batch_finish`, then ``batch_norm_finish``), bit for
bit the one-candidate loop's; the screening instance
(:func:`~lbkan_fmu.networks.kan_batch_norm.kan_batch_finish_screen`) takes the same update in one
pass from the fused step and the lane's copy, with the switches on estimates.  Here: after the
same forward pass and back-propagation, the two ends agree to rounding on lanes on the ball (the
projection active), just inside it, crossing it and far inside it; every lane ends inside the
ball; the norm estimates bound the new ``‖θ̂‖²``; a NaN lane stays NaN.
"""

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.loop.signals import sinusoid_into
from cosim.studies.init_search import draw_candidates, search_problem
from lbkan_fmu.law import GAMMA, THETA_BAR
from lbkan_fmu.networks import kan_batch
from lbkan_fmu.networks.kan_batch_norm import (V_ERR, V_N2, V_NEAR, batch_law, batch_norm_finish, kan_batch_finish,
                                               kan_batch_finish_screen, kan_batch_gather_near, kan_batch_norm_sync)

SCEN = sc.Scenario()
C = 16


def _block(radii, seed=3):
    """``(loop, thT, nb, x, xd, xd_dot)``: candidates scaled to ``radii[c] · θ̄`` and a spread of states."""
    loop = search_problem(SCEN, "lbkan", 1.0, 1_000_000)
    thT = np.ascontiguousarray(draw_candidates(SCEN, "lbkan", C, 1_000_000).T)
    bar = loop.gains[THETA_BAR]
    thT *= np.asarray(radii) * bar / np.sqrt((thT * thT).sum(axis=0))
    rng = np.random.default_rng(seed)
    x = np.ascontiguousarray(rng.uniform(-2.0, 2.0, (loop.x0.shape[0], C)))
    xd, xd_dot = np.empty(loop.x0.shape[0]), np.empty(loop.x0.shape[0])
    sinusoid_into(0.3, loop.ref, xd, xd_dot)
    return loop, thT, kan_batch.kan_batch_arrays(loop.ip, C), x, xd, xd_dot


def _step(radii, screen, nan_lane=None):
    """``(θ̂_{k+1}, vec, hγ, θ̄, tg)`` after one exact forward pass and back-propagation and either end."""
    loop, thT, nb, x, xd, xd_dot = _block(radii)
    if nan_lane is not None:
        thT[5, nan_lane] = np.nan
    act, dlt, X, dX, span, tmp, cols, vec, rows, buf = nb
    e, u, phi = (np.empty_like(x) for _ in range(3))
    kan_batch_norm_sync(thT, vec)
    kan_batch.kan_batch_forward(x, thT, loop.ip, loop.fp, act, X, dX, span, tmp, rows, buf, phi)
    batch_law(x, xd, xd_dot, phi, loop.gains, e, u)
    bar, hg = loop.gains[THETA_BAR], loop.h * loop.gains[GAMMA]
    kan_batch_gather_near(thT, bar, vec, cols)
    kan_batch.kan_batch_backward_add(hg, e, thT, loop.ip, X, dX, span, dlt, vec)
    tg = vec[0].copy()
    if screen:
        kan_batch_finish_screen(thT, bar, hg, vec, cols)
    else:
        kan_batch_finish(thT, loop.ip, X, span, dlt, bar, hg, vec, cols)
        batch_norm_finish(thT, bar, hg, vec, cols)
    return thT, vec, hg, bar, tg


#: On the ball (rounded either side), a hair inside it, 10⁻⁹ outside the band, far inside.
RADII = [1.0, 1.0 + 2e-16, 1.0 - 2e-16, 1.0 - 1e-12, 1.0 - 1e-7, 0.5, 1.0, 1.0,
         0.999, 1.0, 1.0 - 1e-10, 1.0, 0.2, 1.0, 1.0 - 1e-15, 1.0]


def test_the_screening_end_of_a_step_is_the_exact_one_to_rounding():
    exact, vec_e, hg, bar, tg = _step(RADII, screen=False)
    got, vec_s, _, _, _ = _step(RADII, screen=True)
    start = _block(RADII)[1]
    n2_0 = (start * start).sum(axis=0)
    # A lane whose ‖θ̂‖² is within rounding of θ̄² with θ̂ᵀg > 0 takes the projection or not by how its
    # sum rounds (the exact kernels: dot's order; the screening one: the re-summed estimate); the two
    # sides of that switch differ at O((hγ)²), bounded by ‖θ̂_{k+1} − θ̂_k‖² / θ̄.  Every other lane
    # is the exact step's to the rounding of θ̂ (|θ̂| ≤ θ̄).
    switch = (np.abs(n2_0 - bar * bar) <= 1e-13 * bar * bar) & (tg > 0)
    assert switch.sum() >= 3 and (~switch).sum() >= 8
    diff = np.abs(got - exact).max(axis=0)
    step2 = ((exact - start) ** 2).sum(axis=0)
    assert (step2 > 0).all()
    assert diff[~switch].max() <= 1e-14 * bar
    assert (diff[switch] <= step2[switch] / bar).all()
    norms = np.sqrt((got * got).sum(axis=0))
    assert (norms <= bar * (1 + 1e-13)).all()                          # every lane inside the ball
    assert (norms[switch] >= bar * (1 - 1e-13)).all()                  # the ones on it stay on it
    n2 = (got * got).sum(axis=0)
    assert (np.abs(vec_s[V_N2] - n2) <= vec_s[V_ERR] + 1e-15 * n2).all()   # the estimates bound ‖θ̂‖²
    assert (vec_s[V_NEAR] == 0).all()
    np.testing.assert_allclose(vec_s[V_N2], vec_e[V_N2], rtol=1e-13)


def test_a_lane_far_inside_the_ball_is_the_fused_step_bit_for_bit():
    radii = [0.5] * C
    exact, _, _, _, _ = _step(radii, screen=False)
    got, _, _, _, _ = _step(radii, screen=True)
    np.testing.assert_array_equal(got, exact)


@pytest.mark.parametrize("lane", [0, 5])            # on the ball (redone), inside it (the estimate)
def test_a_nan_lane_stays_nan_and_its_neighbours_are_unchanged(lane):
    radii = [1.0 if c % 2 == 0 else 0.5 for c in range(C)]
    got, vec, _, _, _ = _step(radii, screen=True, nan_lane=lane)
    clean, _, _, _, _ = _step(radii, screen=True)
    assert np.isnan(got[:, lane]).any() and not np.isfinite(vec[V_N2, lane])
    others = np.arange(C) != lane
    np.testing.assert_array_equal(got[:, others], clean[:, others])
