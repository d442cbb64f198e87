"""Uniform B-spline bases on a KAN grid: the local (hot-path) kernel and a dense view.

Grid convention (docs/method.md §2, as pykan's ``extend_grid``): on ``[a, b]`` with
``G`` intervals of width ``h = (b - a) / G`` and spline degree ``k`` the knots
are ``t_i = a + (i - k) h`` for ``i = 0 … G + 2k``, and there are
``M = G + k`` basis functions ``B_0 … B_{M-1}``; ``B_m`` is supported on
``[t_m, t_{m+k+1})``.  The bases sum to one on ``[a, b]`` and are all zero
outside ``[t_0, t_{G+2k})``.

At any ``x`` at most ``k + 1`` bases are non-zero: those of the knot span
``mu = floor((x - t_0) / h)``, i.e. ``B_{mu-k} … B_mu``.  Because the knots are
uniform, the Cox–de Boor recursion's denominators are integers times ``h`` and
cancel, so the local kernel works in the span coordinate ``s = (x - t_mu)/h``
(de Boor's triangular scheme, Piegl & Tiller algorithm A2.2).
"""

from __future__ import annotations

import numpy as np
from lbkan_fmu.jit import inline_kernel


@inline_kernel
def local_basis(x, lo, h, G, k, buf, off):
    """Evaluate the ``k + 1`` bases that can be non-zero at ``x``, and their derivatives.

    Parameters
    ----------
    x : float
        Evaluation point.
    lo, h : float
        Left end ``a`` of the grid range and the knot spacing.
    G, k : int
        Grid size and spline degree.
    buf : ndarray
        Output, written at ``buf[off + r] = B_{m0+r}(x)`` and
        ``buf[off + k + 1 + r] = B'_{m0+r}(x)`` for ``r = 0 … k``.  (Offsets
        rather than slices: this runs in the innermost loop.)
    off : int

    Returns
    -------
    int
        ``m0``, the index of the first of the ``k + 1`` consecutive bases
        ``B_{m0} … B_{m0+k}`` that the outputs refer to, always within
        ``0 … M-1`` so that callers need no bounds checks: near the ends of
        the extended grid the window is shifted inwards and the bases not
        active at ``x`` get zeros; outside the extended grid everything is
        zero (``m0 = 0``).
    """
    z = (x - lo) / h + k          # position in units of h from t_0
    if not (z >= 0.0 and z < G + 2 * k):   # also rejects NaN
        for r in range(k + 1):
            buf[off + r] = 0.0
            buf[off + k + 1 + r] = 0.0
        return 0
    mu = int(np.floor(z))
    s = z - mu
    first = mu - k
    M = G + k
    if k == 3 and first >= 0 and mu < M:
        # The cubic case in closed form (the paper's k): same values as the
        # recursion below, a third of the cost; only for interior spans.
        r_ = 1.0 - s
        s2 = s * s
        buf[off + 0] = r_ * r_ * r_ / 6.0
        buf[off + 1] = (3.0 * s2 * s - 6.0 * s2 + 4.0) / 6.0
        buf[off + 2] = (-3.0 * s2 * s + 3.0 * s2 + 3.0 * s + 1.0) / 6.0
        buf[off + 3] = s2 * s / 6.0
        ih = 1.0 / h
        buf[off + k + 1 + 0] = -0.5 * r_ * r_ * ih
        buf[off + k + 1 + 1] = (1.5 * s2 - 2.0 * s) * ih
        buf[off + k + 1 + 2] = (-1.5 * s2 + s + 0.5) * ih
        buf[off + k + 1 + 3] = 0.5 * s2 * ih
        return first
    # Degree-0 .. degree-(k-1) triangle; keep degree k-1 for the derivative.
    buf[off + 0] = 1.0
    for j in range(1, k + 1):
        if j == k:
            for r in range(k):
                buf[off + k + 1 + r] = buf[off + r]       # degree k-1 values, basis index mu-k+1+r
        saved = 0.0
        inv_j = 1.0 / j
        for r in range(j):
            temp = buf[off + r] * inv_j
            buf[off + r] = saved + (r + 1 - s) * temp
            saved = (s + j - r - 1) * temp
        buf[off + j] = saved
    if k == 0:
        buf[off + k + 1 + 0] = 0.0
    else:
        # B'_{i,k} = (B_{i,k-1} - B_{i+1,k-1}) / h on uniform knots.
        prev = 0.0
        for r in range(k + 1):
            cur = buf[off + k + 1 + r] if r < k else 0.0
            buf[off + k + 1 + r] = (prev - cur) / h
            prev = cur
    # Shift the window inside 0 … M-1 (only one end can need it, as M >= k + 1).
    shift = -first if first < 0 else min(0, M - 1 - k - first)
    if shift > 0:           # left end: bases first … -1 do not exist
        for r in range(k + 1):
            src = r + shift
            buf[off + r] = buf[off + src] if src <= k else 0.0
            buf[off + k + 1 + r] = buf[off + k + 1 + src] if src <= k else 0.0
    elif shift < 0:         # right end: bases M … first+k do not exist
        for r in range(k, -1, -1):
            src = r + shift
            buf[off + r] = buf[off + src] if src >= 0 else 0.0
            buf[off + k + 1 + r] = buf[off + k + 1 + src] if src >= 0 else 0.0
    return first + shift


def basis(x, lo: float, hi: float, G: int, k: int):
    """Dense basis values and derivatives at the points ``x``.

    Parameters
    ----------
    x : array_like, shape (p,)
    lo, hi : float
        Grid range ``[a, b]``.
    G, k : int
        Grid size and spline degree.

    Returns
    -------
    B, dB : ndarray, shape (p, G + k)
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    h = (hi - lo) / G
    M = G + k
    B = np.zeros((x.size, M))
    dB = np.zeros((x.size, M))
    buf = np.empty(2 * (k + 1))
    for p, xp in enumerate(x):
        m0 = local_basis(float(xp), lo, h, G, k, buf, 0)
        B[p, m0:m0 + k + 1] = buf[:k + 1]
        dB[p, m0:m0 + k + 1] = buf[k + 1:]
    return B, dB


def knots(lo: float, hi: float, G: int, k: int) -> np.ndarray:
    """The extended knot vector ``t_0 … t_{G+2k}``, shape ``(G + 2k + 1,)``."""
    h = (hi - lo) / G
    return lo + (np.arange(G + 2 * k + 1) - k) * h
