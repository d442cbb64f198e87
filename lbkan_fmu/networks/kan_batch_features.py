"""The features of the batched KAN step: SiLU and the B-spline rows of one node for a block of candidates.

Part of :mod:`lbkan_fmu.networks.kan_batch` (which says why the rows are
dense and the loops branch-free): :func:`node_features` fills ``X[node]``,
``dX[node]`` (M+1, C) and ``span[node]`` from the node's inputs, with the
values of :func:`lbkan_fmu.networks.kan_kernels.silu` and
:func:`lbkan_fmu.networks.bspline.local_basis`, bit for bit per lane.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import inline_kernel
from lbkan_fmu.networks.bspline import cubic_interior, cubic_recursion, local_basis
from lbkan_fmu.screen_math import libm_exp


def features_with(exp):
    """:func:`node_features` with SiLU's exponential ``exp`` (an inlined scalar kernel).

    The exact kernels take the C library's (:func:`lbkan_fmu.screen_math.libm_exp`,
    :func:`node_features` itself), the search's screening loop the polynomial
    :func:`lbkan_fmu.screen_math.exp`, with which the loop over the lanes is SIMD code too.
    ``exp`` is a free variable numba inlines: one source, compiled once per function.
    """

    @inline_kernel
    def features(act, node, lo, hh, G, k, X, dX, span, tmp, buf):
        C = act.shape[1]
        for c in range(C):
            tmp[0, c] = exp(-act[node, c])      # libm's: one call per lane, outside the SIMD loop
        for c in range(C):                          # no branches: a SIMD loop
            x = act[node, c]
            sig = 1.0 / (1.0 + tmp[0, c])
            X[node, 0, c] = x * sig
            dX[node, 0, c] = sig * (1.0 + x * (1.0 - sig))
        if k == 3:
            cubic_features(act, node, lo, hh, G, X, dX, span, tmp)
            return
        M = G + k
        span[node, 0] = 1
        span[node, 1] = M
        for c in range(C):
            m0 = local_basis(act[node, c], lo, hh, G, k, buf, 0)
            for m in range(1, M + 1):
                X[node, m, c] = 0.0
                dX[node, m, c] = 0.0
            for r in range(k + 1):
                X[node, 1 + m0 + r, c] = buf[r]
                dX[node, 1 + m0 + r, c] = buf[k + 1 + r]

    return features


@inline_kernel
def cubic_span(x, lo, hh, Mf, Ef):
    """``(mu, s, interior)`` of a cubic node input ``x``: the knot span ``mu`` (as a float; -8 off the
    extended grid, ``Ef = G + 6`` spans), the position ``s`` in it, and whether ``local_basis`` takes
    the closed form there (``3 ≤ mu < Mf = G + 3``; false for NaN)."""
    z = (x - lo) / hh + 3.0
    mu = np.floor(z) if (z >= 0.0) & (z < Ef) else -8.0
    return mu, z - mu, (z >= 3.0) & (z < Mf)


@inline_kernel
def cubic_features(act, node, lo, hh, G, X, dX, span, tmp):
    """The spline rows of :func:`node_features` for ``k = 3``, in SIMD loops over the lanes.

    Each lane's four values come from :func:`~lbkan_fmu.networks.bspline.cubic_interior`
    on an interior span and from :func:`~lbkan_fmu.networks.bspline.cubic_recursion`
    near the ends of the extended grid, as ``local_basis`` takes them; there a
    lane's bases outside ``0 … M−1`` do not exist, and off the extended grid it has none.
    """
    C = act.shape[1]
    M = G + 3
    ih = 1.0 / hh
    Mf, Ef = float(M), float(G + 6)
    n_end = 0
    for c in range(C):
        mu, s, interior = cubic_span(act[node, c], lo, hh, Mf, Ef)
        b0, b1, b2, b3, d0, d1, d2, d3 = cubic_interior(s, ih)
        tmp[1, c] = mu - 3.0                    # the lane's first basis (off the grid -11: none)
        tmp[2, c], tmp[3, c], tmp[4, c], tmp[5, c] = b0, b1, b2, b3
        tmp[6, c], tmp[7, c], tmp[8, c], tmp[9, c] = d0, d1, d2, d3
        n_end += 0 if interior else 1
    if n_end > 0:
        # Again with the recursion where a lane is off the interior.  The loop reads
        # only ``act``: reading back ``tmp`` too would keep LLVM from making it SIMD code.
        for c in range(C):
            mu, s, interior = cubic_span(act[node, c], lo, hh, Mf, Ef)
            b0, b1, b2, b3, d0, d1, d2, d3 = cubic_interior(s, ih)
            e0, e1, e2, e3, f0, f1, f2, f3 = cubic_recursion(s, hh)
            tmp[2, c] = b0 if interior else e0
            tmp[3, c] = b1 if interior else e1
            tmp[4, c] = b2 if interior else e2
            tmp[5, c] = b3 if interior else e3
            tmp[6, c] = d0 if interior else f0
            tmp[7, c] = d1 if interior else f1
            tmp[8, c] = d2 if interior else f2
            tmp[9, c] = d3 if interior else f3
    # Rows of X[node] that are zero for every lane are skipped by all the
    # loops over features (exact zeros add nothing): the candidates track
    # the same reference, so their spans are close and most rows are.
    # The bases in use as a bit mask: an integer OR is a SIMD reduction, a
    # floating-point min/max chain is not.
    if M > 60:                                  # (a grid too fine for the mask: every row)
        qlo, qhi = 1, M
    else:
        bits = 0
        for c in range(C):
            f = int(tmp[1, c])
            lo_b = min(max(f, 0), M - 1)
            hi_b = min(max(f + 3, 0), M - 1)
            bits |= ((2 << hi_b) - (1 << lo_b)) if f >= -3 else 0
        qlo, qhi = 1, 0                         # no basis in use: an empty range
        if bits != 0:
            while (bits >> (qlo - 1)) & 1 == 0:
                qlo += 1
            qhi = qlo
            while bits >> qhi != 0:
                qhi += 1
    span[node, 0] = qlo
    span[node, 1] = qhi
    if n_end == 0 and qhi - qlo == 3:
        # Every lane on the same interior span (most nodes, most steps): the
        # four rows are the closed-form values, copied row by row.
        for r in range(4):
            for c in range(C):
                X[node, qlo + r, c] = tmp[2 + r, c]
                dX[node, qlo + r, c] = tmp[6 + r, c]
        return
    for m in range(qlo, qhi + 1):
        for c in range(C):
            X[node, m, c] = 0.0
            dX[node, m, c] = 0.0
    # Scatter each lane's values (a select per row and lane is slower).
    for c in range(C):
        f = int(tmp[1, c])
        if f >= 0 and f + 3 < M:
            for r in range(4):
                X[node, 1 + f + r, c] = tmp[2 + r, c]
                dX[node, 1 + f + r, c] = tmp[6 + r, c]
        elif f >= -3:
            for r in range(max(0, -f), min(4, M - f)):
                X[node, 1 + f + r, c] = tmp[2 + r, c]
                dX[node, 1 + f + r, c] = tmp[6 + r, c]


#: ``X[node], dX[node]`` (M+1, C) from the node's inputs ``act[node]`` (C,), every candidate:
#: ``node_features(act, node, lo, hh, G, k, X, dX, span, tmp, buf)``, the values of
#: :func:`lbkan_fmu.networks.kan_kernels.silu` and of :func:`lbkan_fmu.networks.bspline.local_basis`.
#: Only rows ``span[node, 0] … span[node, 1]`` of the splines (and row 0, SiLU) can be non-zero; the
#: rows outside are left as they are and must not be read.
node_features = features_with(libm_exp)
