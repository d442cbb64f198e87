"""The screening step's projection and rescale (:func:`lbkan_fmu.networks.kan_batch_norm.screen_ball_finish`)
against ``lb_step``'s update lane by lane (:func:`lbkan_fmu.law.projected_euler_update`, an independent
reference: two sums, the coefficient, the scale, the add, the rescale)."""

from __future__ import annotations

import numpy as np

from lbkan_fmu.law import projected_euler_update
from lbkan_fmu.networks.kan_batch_norm import (V_ERR, V_G2, V_N2, V_NEAR, V_TG, kan_batch_gather_near,
                                               kan_batch_norm_sync, screen_ball_finish)

P, C, THETA_BAR, GAMMA, H = 576, 24, 5.0, 4.2, 1e-3


def _lanes(rng):
    """θ̂ (P, C) and g (P, C): lanes just beyond the ball moving out and in, just inside it, crossing it,
    far inside.  (Exactly on it the projection's switch falls by the rounding of ``‖θ̂‖²``, which the
    screening takes from its estimate: not this test's subject.)"""
    theta = rng.standard_normal((P, C))
    g = 50.0 * rng.standard_normal((P, C))
    radius = np.array([THETA_BAR * (1 + 1e-9), THETA_BAR * (1 + 1e-9), THETA_BAR * (1 - 1e-12), THETA_BAR * 0.9999,
                       1.0, 4.0] * (C // 6))
    theta *= radius / np.linalg.norm(theta, axis=0)
    for c in range(1, C, 6):                    # beyond the ball, moving inwards: no projection
        g[:, c] -= 2.0 * (g[:, c] @ theta[:, c]) / (theta[:, c] @ theta[:, c]) * theta[:, c]
    for c in range(0, C, 6):                    # beyond the ball, moving outwards: projected
        if g[:, c] @ theta[:, c] < 0:
            g[:, c] = -g[:, c]
    return theta, g


def test_the_screening_update_is_lb_steps_up_to_rounding():
    rng = np.random.default_rng(7)
    theta, g = _lanes(rng)
    hg = H * GAMMA
    vec = np.zeros((8, C))
    thT = theta.copy()
    kan_batch_norm_sync(thT, vec)
    cols = np.zeros((C, P))
    kan_batch_gather_near(thT, THETA_BAR, vec, cols)
    assert vec[V_NEAR].sum() == C // 2          # the lanes at the ball flagged (those beyond and just inside)
    vec[V_TG] = np.einsum("pc,pc->c", theta, g)
    vec[V_G2] = np.einsum("pc,pc->c", g, g)
    thT += hg * g                                # the fused pass's θ̂ + hγ g
    screen_ball_finish(thT, THETA_BAR, hg, vec, cols)
    for c in range(C):
        ref = theta[:, c].copy()
        projected_euler_update(ref, g[:, c].copy(), GAMMA, H, THETA_BAR)
        np.testing.assert_allclose(thT[:, c], ref, rtol=0, atol=1e-12 * THETA_BAR, err_msg=f"lane {c}")
        assert abs(vec[V_N2, c] - ref @ ref) <= 1e-12 * THETA_BAR ** 2 and vec[V_ERR, c] >= 0.0
    assert np.all(np.linalg.norm(thT, axis=0) <= THETA_BAR * (1 + 1e-14))
    moved_out = [c for c in range(0, C, 6)]
    assert all(np.linalg.norm(thT[:, c]) > THETA_BAR * (1 - 1e-12) for c in moved_out)   # kept on the ball
