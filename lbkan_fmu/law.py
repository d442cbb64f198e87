"""The Lyapunov-based control and update laws (SPEC §4), shared by every network.

Pure functions only.  The compiled ones run inside the step kernels; the
plain-NumPy :func:`project` is the public, readable statement of the
projection operator and the reference the tests check the compiled update
against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lbkan_fmu.jit import inline_kernel


def project(theta: np.ndarray, tau: np.ndarray, theta_bar: float) -> np.ndarray:
    """Projection of the update direction onto the ball ``‖θ̂‖ ≤ θ̄``.

    ``proj(τ) = τ`` if ``‖θ̂‖ < θ̄`` or ``θ̂ᵀτ ≤ 0``, else
    ``(I − θ̂θ̂ᵀ/‖θ̂‖²) τ`` (the component pointing out of the ball removed).

    Parameters
    ----------
    theta, tau : ndarray, shape (p,)
    theta_bar : float

    Returns
    -------
    ndarray, shape (p,)
    """
    theta = np.asarray(theta, dtype=float)
    tau = np.asarray(tau, dtype=float)
    n2 = float(theta @ theta)
    tt = float(theta @ tau)
    if n2 < theta_bar**2 or tt <= 0.0:
        return tau.copy()
    return tau - theta * (tt / n2)


@inline_kernel
def control_law(phi, e, xd_dot, k_e, k_s, u):
    """``u = −Φ̂ − k_e e − k_s sgn(e) + ẋd`` (paper Eq. Control law), into ``u``."""
    for i in range(u.shape[0]):
        u[i] = -phi[i] - k_e * e[i] - k_s * np.sign(e[i]) + xd_dot[i]


# Relaxed FP (reassociation, FMA, reciprocals) lets LLVM vectorise the
# reductions over θ̂, the only long loops of a step; NaN and infinity
# semantics are kept so divergence is still seen.
@njit(cache=True, error_model="numpy", fastmath={"reassoc", "nsz", "arcp", "contract", "afn"})
def projected_euler_update(theta, g, gamma, h, theta_bar):
    """``θ̂ ← θ̂ + h·proj(Γ g)`` with ``Γ = γ I``, then rescale onto the ball.

    In place.  The rescale by ``min(1, θ̄/‖θ̂‖)`` makes the bound hold at every
    sample, which the continuous-time projection alone does not guarantee
    after an Euler step (SPEC §4).

    Parameters
    ----------
    theta : ndarray, shape (p,)
        Updated in place.
    g : ndarray, shape (p,)
        ``Φ̂'ᵀ e``.
    gamma, h, theta_bar : float

    Returns
    -------
    float
        ``‖θ̂‖`` after the update.
    """
    n = theta.shape[0]
    n2 = 0.0
    tg = 0.0
    for i in range(n):
        n2 += theta[i] * theta[i]
        tg += theta[i] * g[i]
    c = 0.0
    if n2 >= theta_bar * theta_bar and tg > 0.0:
        c = tg / n2
    hg = h * gamma
    m2 = 0.0
    for i in range(n):
        v = theta[i] + hg * (g[i] - c * theta[i])
        theta[i] = v
        m2 += v * v
    if m2 > theta_bar * theta_bar:
        s = theta_bar / np.sqrt(m2)
        for i in range(n):
            theta[i] *= s
        return theta_bar
    return np.sqrt(m2)
