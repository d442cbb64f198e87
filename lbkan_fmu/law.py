"""The Lyapunov-based control and update laws (docs/method.md §3), shared by every network.

Pure functions only.  The compiled ones run inside the step kernels; the
plain-NumPy :func:`project` is the public, readable statement of the
projection operator and the reference the tests check the compiled update
against.
"""

from __future__ import annotations

import numpy as np
from lbkan_fmu.jit import inline_kernel, kernel, vector_kernel

#: Index of each gain in the ``gains`` array the kernels take: ``[k_e, k_s, γ, θ̄]``.
K_E, K_S, GAMMA, THETA_BAR = 0, 1, 2, 3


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


@vector_kernel
def dot(a, b):
    """``aᵀb`` of two vectors of equal length."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


#: Entries shrunk below this are set to zero.  On the ball every step scales
#: θ̂ by a factor just below one, so entries that never get a gradient (the
#: B-splines of regions the state never visits) decay geometrically into
#: subnormal numbers, whose arithmetic is 10-100x slower; far below any
#: meaningful parameter, flushing them changes nothing else.
TINY = 1e-150


@vector_kernel
def scale(theta, factor):
    """``θ̂ ← factor · θ̂`` in place, flushing entries below :data:`TINY` to zero."""
    for i in range(theta.shape[0]):
        v = theta[i] * factor
        theta[i] = v if abs(v) >= TINY else 0.0


@inline_kernel
def projection_coefficient(n2, tg, theta_bar):
    """``c`` with ``proj(τ) = τ − c θ̂`` for ``τ = Γ g``, ``Γ = γ I`` (γ cancels).

    ``n2 = ‖θ̂‖²`` and ``tg = θ̂ᵀ g``: ``c = tg / n2`` when ``‖θ̂‖ ≥ θ̄`` and
    ``θ̂ᵀτ > 0``, else 0.
    """
    if n2 >= theta_bar * theta_bar and tg > 0.0:
        return tg / n2
    return 0.0


@vector_kernel
def rescale_to_ball(theta, theta_bar):
    """``θ̂ ← min(1, θ̄/‖θ̂‖) θ̂`` in place; return the new ``‖θ̂‖``.

    After an Euler step the continuous-time projection alone does not keep
    ``‖θ̂‖ ≤ θ̄``; this makes the bound hold at every sample (docs/method.md §3).
    """
    m2 = 0.0
    for i in range(theta.shape[0]):
        m2 += theta[i] * theta[i]
    if m2 > theta_bar * theta_bar:
        scale(theta, theta_bar / np.sqrt(m2))
        return theta_bar
    return np.sqrt(m2)


@kernel
def projected_euler_update(theta, g, gamma, h, theta_bar):
    """``θ̂ ← θ̂ + h·proj(Γ g)`` with ``Γ = γ I``, then :func:`rescale_to_ball`.

    In place, for a dense ``g``; the step kernels use the same three pieces
    (coefficient, scale, add) with a sparse add where the network allows.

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
    c = projection_coefficient(dot(theta, theta), dot(theta, g), theta_bar)
    hg = h * gamma
    if c != 0.0:
        scale(theta, 1.0 - hg * c)
    for i in range(theta.shape[0]):
        theta[i] += hg * g[i]
    return rescale_to_ball(theta, theta_bar)
