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
from lbkan_fmu import screen_math as sm


def features_with(exp, cubic):
    """:func:`node_features` with SiLU's exponential ``exp`` (an inlined scalar kernel) and the
    cubic rows ``cubic`` (:func:`cubic_features`' signature).

    The exact kernels take the C library's ``exp`` (:func:`lbkan_fmu.screen_math.libm_exp`) and
    :func:`cubic_features` (:func:`node_features` itself), the search's screening loop the
    polynomial :func:`lbkan_fmu.screen_math.exp`, with which the loop over the lanes is SIMD code
    too, and :func:`cubic_features_screen`.  Both are free variables numba inlines: one source,
    compiled once per function.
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
            cubic(act, node, lo, hh, G, X, dX, span, tmp)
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
def cubic_span_screen(x, lo, hh, Mf, Ef):
    """:func:`cubic_span` with the division by ``hh`` a product with ``1/hh`` (hoisted out of the lanes'
    loop): the screening instance's, where a lane may fall in the neighbouring span at a knot
    (the cubic bases and their derivatives are continuous there)."""
    z = (x - lo) * (1.0 / hh) + 3.0
    mu = np.floor(z) if (z >= 0.0) & (z < Ef) else -8.0
    return mu, z - mu, (z >= 3.0) & (z < Mf)


@inline_kernel
def cubic_interior_screen(s, ih):
    """:func:`~lbkan_fmu.networks.bspline.cubic_interior`'s polynomials in Horner form times one sixth
    (no division; each value within a few ulp of it, for the screening instance)."""
    r_ = 1.0 - s
    s2 = s * s
    sixth = 1.0 / 6.0
    return (r_ * r_ * r_ * sixth, ((3.0 * s - 6.0) * s2 + 4.0) * sixth, (((-3.0 * s + 3.0) * s + 3.0) * s + 1.0) * sixth,
            s2 * s * sixth, -0.5 * r_ * r_ * ih, (1.5 * s - 2.0) * s * ih, ((-1.5 * s + 1.0) * s + 0.5) * ih,
            0.5 * s2 * ih)


@inline_kernel
def cubic_recursion_screen(s, h):
    """:func:`~lbkan_fmu.networks.bspline.cubic_recursion` with the derivatives' divisions by ``h``
    products with ``1/h`` (the screening instance's)."""
    c0, c1, c2, c3, e0, e1, e2, e3 = cubic_recursion(s, 1.0)        # x / 1.0 is x: no division left
    ih = 1.0 / h
    return c0, c1, c2, c3, e0 * ih, e1 * ih, e2 * ih, e3 * ih


def cubic_features_with(span_of, interior_of, recursion_of):
    """:func:`cubic_features` over the span, interior and end-span kernels ``span_of``, ``interior_of``,
    ``recursion_of`` (the signatures of :func:`cubic_span`, ``cubic_interior``, ``cubic_recursion``):
    the exact ones, or the screening instance's without divisions (``*_screen``).

    The rows, in SIMD loops over the lanes: each lane's four values come from ``interior_of``
    on an interior span and from ``recursion_of`` near the ends of the extended grid, as
    ``local_basis`` takes them; there a lane's bases outside ``0 … M−1`` do not exist, and off
    the extended grid it has none.
    """

    @inline_kernel
    def cubic_rows(act, node, lo, hh, G, X, dX, span, tmp):
        C = act.shape[1]
        M = G + 3
        ih = 1.0 / hh
        Mf, Ef = float(M), float(G + 6)
        n_end = 0
        for c in range(C):
            mu, s, interior = span_of(act[node, c], lo, hh, Mf, Ef)
            b0, b1, b2, b3, d0, d1, d2, d3 = interior_of(s, ih)
            tmp[1, c] = mu - 3.0                    # the lane's first basis (off the grid -11: none)
            tmp[2, c], tmp[3, c], tmp[4, c], tmp[5, c] = b0, b1, b2, b3
            tmp[6, c], tmp[7, c], tmp[8, c], tmp[9, c] = d0, d1, d2, d3
            n_end += 0 if interior else 1
        if n_end > 0:
            # Again with the recursion where a lane is off the interior.  The loop reads
            # only ``act``: reading back ``tmp`` too would keep LLVM from making it SIMD code.
            for c in range(C):
                mu, s, interior = span_of(act[node, c], lo, hh, Mf, Ef)
                b0, b1, b2, b3, d0, d1, d2, d3 = interior_of(s, ih)
                e0, e1, e2, e3, f0, f1, f2, f3 = recursion_of(s, hh)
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

    return cubic_rows


#: The spline rows of :func:`node_features` for ``k = 3``: ``cubic_features(act, node, lo, hh, G, X, dX, span, tmp)``.
cubic_features = cubic_features_with(cubic_span, cubic_interior, cubic_recursion)
#: :func:`cubic_features` without divisions (the search's screening instance; not bit for bit).
cubic_features_screen = cubic_features_with(cubic_span_screen, cubic_interior_screen, cubic_recursion_screen)

#: ``X[node], dX[node]`` (M+1, C) from the node's inputs ``act[node]`` (C,), every candidate:
#: ``node_features(act, node, lo, hh, G, k, X, dX, span, tmp, buf)``, the values of
#: :func:`lbkan_fmu.networks.kan_kernels.silu` and of :func:`lbkan_fmu.networks.bspline.local_basis`.
#: Only rows ``span[node, 0] … span[node, 1]`` of the splines (and row 0, SiLU) can be non-zero; the
#: rows outside are left as they are and must not be read.
node_features = features_with(sm.libm_exp, cubic_features)
#: :func:`node_features` of the search's screening loop: SiLU's ``exp`` the polynomial
#: :func:`lbkan_fmu.screen_math.exp`, the spline rows :data:`cubic_features_screen`.
node_features_screen = features_with(sm.exp, cubic_features_screen)
