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
    if k == 3:
        # The paper's k: the closed form on the interior spans (a third of
        # the recursion's cost), the recursion written out near the ends.
        interior = first >= 0 and mu < M
        vals = cubic_interior(s, 1.0 / h) if interior else cubic_recursion(s, h)
        for r in range(8):
            buf[off + r] = vals[r]
        if interior:
            return first            # the window needs no shift
    else:
        _recursion(s, h, k, buf, off)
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


@inline_kernel
def cubic_interior(s, ih):
    """The four cubic bases of a span and their derivatives in closed form, at ``s`` in [0, 1).

    ``(B_0, …, B_3, B'_0, …, B'_3)`` of the span (``B_r`` the basis ``mu − 3 + r``), ``ih = 1/h``.
    Uniform knots make every span's pieces the same polynomials; this rounds
    differently from :func:`cubic_recursion`, so :func:`local_basis` uses it
    on the interior spans only (as the exported controller's C code does).
    """
    r_ = 1.0 - s
    s2 = s * s
    return (r_ * r_ * r_ / 6.0, (3.0 * s2 * s - 6.0 * s2 + 4.0) / 6.0, (-3.0 * s2 * s + 3.0 * s2 + 3.0 * s + 1.0) / 6.0,
            s2 * s / 6.0, -0.5 * r_ * r_ * ih, (1.5 * s2 - 2.0 * s) * ih, (-1.5 * s2 + s + 0.5) * ih, 0.5 * s2 * ih)


@inline_kernel
def cubic_recursion(s, h):
    """:func:`_recursion` for ``k = 3`` written out, the same operations in the same order (so the same
    doubles): the values of :func:`cubic_interior` as the end spans get them.

    Branch-free, so that a loop over many ``s`` compiles to SIMD code (the batched KAN's end spans).
    """
    # Degree 1 (1/j = 1).
    a0 = 1.0 * 1.0
    b0 = 0.0 + (1.0 - s) * a0
    b1 = (s + 1.0 - 0.0 - 1.0) * a0
    # Degree 2.
    inv = 1.0 / 2.0
    a0, a1 = b0 * inv, b1 * inv
    b0 = 0.0 + (1.0 - s) * a0
    saved = (s + 2.0 - 0.0 - 1.0) * a0
    b1 = saved + (2.0 - s) * a1
    b2 = (s + 2.0 - 1.0 - 1.0) * a1
    # Degree 3, keeping degree 2 for the derivative.
    d0, d1, d2 = b0, b1, b2
    inv = 1.0 / 3.0
    a0, a1, a2 = b0 * inv, b1 * inv, b2 * inv
    c0 = 0.0 + (1.0 - s) * a0
    saved = (s + 3.0 - 0.0 - 1.0) * a0
    c1 = saved + (2.0 - s) * a1
    saved = (s + 3.0 - 1.0 - 1.0) * a1
    c2 = saved + (3.0 - s) * a2
    c3 = (s + 3.0 - 2.0 - 1.0) * a2
    return c0, c1, c2, c3, (0.0 - d0) / h, (d0 - d1) / h, (d1 - d2) / h, (d2 - 0.0) / h


@inline_kernel
def _recursion(s, h, k, buf, off):
    """De Boor's triangle for degree ``k`` at ``s`` in the span: ``buf[off + r]`` the bases ``mu − k + r``
    and ``buf[off + k + 1 + r]`` their derivatives, ``r = 0 … k``."""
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
