"""Batched compiled KAN step: one control sample for a block of ``C`` parameter vectors at once.

The Monte Carlo initialisation (docs/method.md §6) runs the same closed loop for many
candidate ``θ̂(0)``.  Here the candidate index is the innermost, contiguous
dimension of the arrays — ``θ̂`` is ``thT`` of shape ``(p, C)``, states and
errors ``(n, C)``, features ``(n_nodes, M+1, C)`` — so that the loops over
candidates are straight SIMD loops.  :func:`kan_batch_lb_step` is
:func:`lbkan_fmu.lyapunov.lb_step` for ``kind = KAN`` applied to each column
and gives the *same numbers*, bit for bit:

* Dense features.  The candidates' states lie in different knot spans, so
  instead of gathering the ``k + 1`` active splines per candidate, the
  feature rows of all ``M = G + k`` bases are stored, zeros included (rows
  that are zero for every candidate are skipped).  A product with an exact
  zero adds nothing to a sum, so forward pass, back-propagation and update
  see the non-zero terms of :mod:`lbkan_fmu.networks.kan_kernels` in the same order.
  For ``k = 3`` (:mod:`lbkan_fmu.networks.kan_batch_features`) the active values come from the functions ``local_basis``
  takes them from — :func:`~lbkan_fmu.networks.bspline.cubic_interior` on the
  interior spans, :func:`~lbkan_fmu.networks.bspline.cubic_recursion` near the
  ends of the extended grid, where a lane's window is cut — computed in
  branch-free SIMD loops (in the paper scenario about 40 % of the last
  hidden layer's inputs fall off the interior, and before 2026-12-22 each of those went
  through ``local_basis`` alone); other ``k`` take ``local_basis`` lane by lane.
  Where every lane is in the same interior span (most nodes, once the transient
  is over) the values are copied as whole rows instead of scattered lane by lane.
  The forward sums take up to four feature rows per pass over the lanes,
  and the back-propagation up to four outputs, so that the partial sums
  stay in registers between them (same additions, same order; measured
  with the rest about 9 % less time per candidate-step than one row per pass
  and the scatter everywhere, in one sitting).
* No ``fastmath``: without contraction or reassociation a SIMD lane rounds
  exactly like the scalar code, and NaN/inf propagate as there.
* One pass for back-propagation and update.  ``θ̂ += hγ Φ̂'ᵀe`` is applied
  while ``θ̂`` is read for the deltas; it is the whole update wherever the
  projection is inactive.
* ``‖θ̂‖²`` only where it matters: a running estimate with a rigorous error
  bound per candidate, and the exact kernels of ``lb_step`` for a candidate
  near the ball ``‖θ̂‖ = θ̄`` (:mod:`lbkan_fmu.networks.kan_batch_norm`
  says why and how).

Arrays of a block (:func:`kan_batch_arrays`; ``n_act = Σ_l n_l`` over all
layers, ``n_nodes = Σ_{l<L} n_l`` edge inputs): ``act``, ``dlt`` (n_act, C)
activations and back-propagated deltas; ``X``, ``dX`` (n_nodes, M+1, C)
features ``[b, B_0 … B_{M−1}]`` and derivatives; ``span`` (n_nodes, 2) int,
the rows of ``X`` in use (an empty range, ``span[a, 1] < span[a, 0]``, where
no lane has a basis); ``tmp`` (10, C) scratch; ``cols`` (C, p) copies of
the candidates near the ball; ``vec`` (8, C) per-candidate scalars (rows ``V_*``);
``rows`` (M+1,) int and ``buf`` (2(k+1),), the forward pass's scratch.

The kernels of the step make no arrays and are compiled without numba's
reference counts (:data:`lbkan_fmu.jit.step_kernel`): a block step makes
several hundred views of rows (``thT[r]``, ``act[o]``, ``X[a]``), and each
would otherwise count a reference, an atomic pair, where numba's pruning
does not drop it.
The forward pass and the back-propagation are
compiled as :data:`lbkan_fmu.jit.disjoint_step_kernel`: ``θ̂``, the features and the
activations are different allocations (:func:`kan_batch_arrays`), and
told so, LLVM leaves out the run-time overlap checks in front of each of
their short loops over the lanes (about 14 % of a block's instructions).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import disjoint_step_kernel, inline_kernel, kernel, screen_step_kernel, step_kernel
from lbkan_fmu.law import GAMMA, THETA_BAR
from lbkan_fmu.networks.kan_batch_features import node_features as _node_features, node_features_screen
from lbkan_fmu.networks.kan_batch_norm import (V_DD, V_G2, V_T1, V_T2, V_TG, batch_law, batch_norm_finish,
                                               block_records, kan_batch_finish, kan_batch_gather_near,
                                               screen_ball_finish)

#: Index of ``vec`` in :class:`KanBlock` (the loops read it beside the step).
KB_VEC = 7


KanBlock, KanBlockScreen = block_records(
    "KanBlock", "act dlt X dX span tmp cols vec rows buf",
    "The arrays of one KAN block (module docstring), the record :func:`kan_batch_lb_step` takes.", __name__)


@kernel
def kan_batch_arrays(ip, n_cand):
    """Zeroed scratch of one block of ``n_cand`` candidates: a :class:`KanBlock`."""
    L, G, k = ip[0], ip[1], ip[2]
    n_act = ip[3]
    n_nodes = 0
    p = 0
    for l in range(L):
        n_act += ip[4 + l]
        n_nodes += ip[3 + l]
        p += ip[3 + l] * ip[4 + l] * (G + k + 1)
    m1 = G + k + 1
    return KanBlock(np.zeros((n_act, n_cand)), np.zeros((n_act, n_cand)), np.zeros((n_nodes, m1, n_cand)),
                    np.zeros((n_nodes, m1, n_cand)), np.zeros((n_nodes, 2), dtype=np.int64), np.zeros((10, n_cand)),
                    np.zeros((n_cand, p)), np.zeros((8, n_cand)), np.zeros(m1, dtype=np.int64), np.zeros(2 * (k + 1)))


@inline_kernel
def _live_rows(span, a, rows):
    """``rows[:n] = [0, span[a, 0], …, span[a, 1]]`` (SiLU, then the bases any lane uses); returns ``n``."""
    rows[0] = 0
    n = 1
    for q in range(span[a, 0], span[a, 1] + 1):
        rows[n] = q
        n += 1
    return n


@inline_kernel
def _add_rows(acc, thT, Xa, base, stride, rows, n_rows):
    """``acc[c] += thT[base + q·stride, c] · Xa[q, c]`` for ``q`` in ``rows[:n_rows]``, in that order, every lane.

    Up to four rows per pass over the lanes: the partial sum stays in a
    register between them (the same additions in the same order).
    """
    C = acc.shape[0]
    i = 0
    while i + 4 <= n_rows:
        t0, t1, t2, t3 = thT[base + rows[i] * stride], thT[base + rows[i + 1] * stride], \
            thT[base + rows[i + 2] * stride], thT[base + rows[i + 3] * stride]
        x0, x1, x2, x3 = Xa[rows[i]], Xa[rows[i + 1]], Xa[rows[i + 2]], Xa[rows[i + 3]]
        for c in range(C):
            acc[c] = acc[c] + t0[c] * x0[c] + t1[c] * x1[c] + t2[c] * x2[c] + t3[c] * x3[c]
        i += 4
    while i + 2 <= n_rows:
        t0, t1 = thT[base + rows[i] * stride], thT[base + rows[i + 1] * stride]
        x0, x1 = Xa[rows[i]], Xa[rows[i + 1]]
        for c in range(C):
            acc[c] = acc[c] + t0[c] * x0[c] + t1[c] * x1[c]
        i += 2
    if i < n_rows:
        t0, x0 = thT[base + rows[i] * stride], Xa[rows[i]]
        for c in range(C):
            acc[c] += t0[c] * x0[c]


def forward_with(node_features):
    """The body of :func:`kan_batch_forward` over the features kernel ``node_features``
    (:func:`lbkan_fmu.networks.kan_batch_features.features_with`), inlined where it is called."""

    @inline_kernel
    def forward(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi):
        L, G, k = ip[0], ip[1], ip[2]
        M1 = G + k + 1
        C = thT.shape[1]
        for i in range(ip[3]):
            for c in range(C):
                act[i, c] = x[i, c]
        a_off = 0
        toff = 0
        for l in range(L):
            n_in, n_out = ip[3 + l], ip[4 + l]
            for i in range(n_in):
                node_features(act, a_off + i, fp[2 * l], fp[2 * l + 1], G, k, X, dX, span, tmp, buf)
            for j in range(n_out):
                o = a_off + n_in + j
                for c in range(C):
                    act[o, c] = 0.0
                for i in range(n_in):
                    a = a_off + i
                    n_rows = _live_rows(span, a, rows)
                    _add_rows(act[o], thT, X[a], toff + i * M1 * n_out + j, n_out, rows, n_rows)
            a_off += n_in
            toff += n_in * M1 * n_out
        for j in range(ip[3 + L]):
            for c in range(C):
                phi[j, c] = act[a_off + j, c]


    return forward


_forward = forward_with(_node_features)
_forward_screen = forward_with(node_features_screen)


@disjoint_step_kernel
def kan_batch_forward(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi):
    """``phi[:, c] = Φ̂(x[:, c], thT[:, c])`` for every candidate ``c``; fills ``act``, ``X``, ``dX``.

    Parameters
    ----------
    x : ndarray, shape (n_1, C)
    thT : ndarray, shape (p, C)
    ip, fp : ndarray
        Packed architecture (:mod:`lbkan_fmu.networks.kan_kernels`).
    act, X, dX, span, tmp, rows, buf : ndarray
        Block arrays (module docstring).
    phi : ndarray, shape (n_{L+1}, C)
    """
    _forward(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi)


@screen_step_kernel
def kan_batch_forward_screen(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi):
    """:func:`kan_batch_forward` with SiLU's ``exp`` the polynomial :func:`lbkan_fmu.screen_math.exp`,
    the spline rows without divisions (:data:`~lbkan_fmu.networks.kan_batch_features.cubic_features_screen`)
    and ``a·b + c`` contracted into fused multiply-adds (:data:`lbkan_fmu.jit.screen_step_kernel`): the
    search's screening loop, :mod:`cosim.loop.screen_lanes`; close to, not bit for bit, the exact one."""
    _forward_screen(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi)

@inline_kernel
def _step_rows(thT, dlt, r, d, n, s, v):
    """For the ``n`` rows ``j < n`` (1, 2 or 4): ``s += θ̂[r+j]·δ[d+j]`` in order of ``j`` and
    ``θ̂[r+j] += δ[d+j]·v`` (each entry read before it is stepped), every lane.

    Up to four rows per pass over the lanes, so that ``s`` makes one round
    trip to memory per four products (the same additions in the same order).
    """
    C = s.shape[0]
    if n == 4:
        t0, t1, t2, t3 = thT[r], thT[r + 1], thT[r + 2], thT[r + 3]
        e0, e1, e2, e3 = dlt[d], dlt[d + 1], dlt[d + 2], dlt[d + 3]
        for c in range(C):
            a0, a1, a2, a3, vc = t0[c], t1[c], t2[c], t3[c], v[c]
            s[c] = s[c] + a0 * e0[c] + a1 * e1[c] + a2 * e2[c] + a3 * e3[c]
            t0[c] = a0 + e0[c] * vc
            t1[c] = a1 + e1[c] * vc
            t2[c] = a2 + e2[c] * vc
            t3[c] = a3 + e3[c] * vc
    elif n == 2:
        t0, t1 = thT[r], thT[r + 1]
        e0, e1 = dlt[d], dlt[d + 1]
        for c in range(C):
            a0, a1, vc = t0[c], t1[c], v[c]
            s[c] = s[c] + a0 * e0[c] + a1 * e1[c]
            t0[c] = a0 + e0[c] * vc
            t1[c] = a1 + e1[c] * vc
    else:
        t0, e0 = thT[r], dlt[d]
        for c in range(C):
            a0 = t0[c]
            s[c] += a0 * e0[c]
            t0[c] = a0 + e0[c] * v[c]


@inline_kernel
def _backward_add(alpha, e, thT, ip, X, dX, span, dlt, vec):
    """Back-propagate ``e`` (n_{L+1}, C) and take the step ``thT += α Φ̂'ᵀe``, in one pass over ``θ̂``.

    Fills ``dlt`` (but for the first layer's inputs, which nothing reads),
    ``vec[V_TG] = θ̂ᵀΦ̂'ᵀe`` (of the θ̂ before the step) and
    ``vec[V_G2] = ‖Φ̂'ᵀe‖²``.  The sums run in the order of
    :func:`lbkan_fmu.networks.kan_backprop.kan_backward`; each entry of ``θ̂`` gets its
    one product after it has been read, as :func:`~lbkan_fmu.networks.kan_backprop.kan_add_vjp`
    adds it (dense: inactive features add exact zeros).  Block ``l`` of
    ``Φ̂'ᵀe`` is ``vec(δ_{l+1} X_lᵀ)``: its squared norm is
    ``Σ_i ‖X_{l,i}‖² ‖δ_{l+1}‖²`` (used only for the norm estimate).

    Fusing the update into the backward pass is right for every candidate
    the projection leaves alone; :func:`kan_batch_finish` redoes the others.
    """
    L, G, k = ip[0], ip[1], ip[2]
    M1 = G + k + 1
    C = thT.shape[1]
    tg, g2, s, v, dd = vec[V_TG], vec[V_G2], vec[V_T1], vec[V_T2], vec[V_DD]
    a_off = 0
    toff = 0
    for l in range(L - 1):
        toff += ip[3 + l] * M1 * ip[4 + l]
        a_off += ip[3 + l]
    for j in range(ip[3 + L]):
        for c in range(C):
            dlt[a_off + ip[2 + L] + j, c] = e[j, c]
    for c in range(C):
        tg[c] = 0.0
        g2[c] = 0.0
    for l in range(L - 1, -1, -1):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d0 = a_off + n_in
        for c in range(C):
            dd[c] = 0.0
        for j in range(n_out):
            for c in range(C):
                dd[c] += dlt[d0 + j, c] * dlt[d0 + j, c]
        for i in range(n_in):
            a = a_off + i
            base = toff + i * M1 * n_out
            for q in range(M1):
                if q > 0 and (q < span[a, 0] or q > span[a, 1]):
                    continue
                for c in range(C):
                    s[c] = 0.0
                    v[c] = alpha * X[a, q, c]
                    g2[c] += X[a, q, c] * X[a, q, c] * dd[c]
                j = 0
                while j < n_out:
                    n = 4 if n_out - j >= 4 else (2 if n_out - j >= 2 else 1)
                    _step_rows(thT, dlt, base + q * n_out + j, d0 + j, n, s, v)
                    j += n
                if l == 0:
                    for c in range(C):
                        tg[c] += s[c] * X[a, q, c]
                elif q == 0:
                    for c in range(C):
                        dlt[a, c] = s[c] * dX[a, 0, c]
                        tg[c] += s[c] * X[a, 0, c]
                else:
                    for c in range(C):
                        dlt[a, c] += s[c] * dX[a, q, c]
                        tg[c] += s[c] * X[a, q, c]
        if l > 0:
            toff -= ip[2 + l] * M1 * ip[3 + l]
            a_off -= ip[2 + l]


@disjoint_step_kernel
def kan_batch_backward_add(alpha, e, thT, ip, X, dX, span, dlt, vec):
    """:func:`_backward_add`: back-propagate ``e`` and take the step ``thT += α Φ̂'ᵀe`` in one pass over ``θ̂``."""
    _backward_add(alpha, e, thT, ip, X, dX, span, dlt, vec)


@screen_step_kernel
def kan_batch_backward_add_screen(alpha, e, thT, ip, X, dX, span, dlt, vec):
    """:func:`kan_batch_backward_add` with ``a·b + c`` contracted into fused multiply-adds (the screening loop's)."""
    _backward_add(alpha, e, thT, ip, X, dX, span, dlt, vec)


@inline_kernel
def _exact_end(thT, ip, X, span, dlt, theta_bar, hg, vec, cols):
    """The end of the exact step: the lanes near the ball redone with ``lb_step``'s kernels, the estimates."""
    kan_batch_finish(thT, ip, X, span, dlt, theta_bar, hg, vec, cols)
    batch_norm_finish(thT, theta_bar, hg, vec, cols)


@inline_kernel
def _screen_end(thT, ip, X, span, dlt, theta_bar, hg, vec, cols):
    """The end of the screening step: the projection and rescale from the estimates
    (:func:`~lbkan_fmu.networks.kan_batch_norm.screen_ball_finish`)."""
    screen_ball_finish(thT, theta_bar, hg, vec, cols)


def lb_step_with(forward, backward, end):
    """The body of :func:`kan_batch_lb_step` with the forward pass ``forward``, the back-propagation
    ``backward`` and the step's end at the ball ``end`` (kernels of :func:`kan_batch_forward`'s,
    :func:`kan_batch_backward_add`'s and :func:`_exact_end`'s signatures), inlined where it is called."""

    @inline_kernel
    def lb_step(x, xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi):
        act, dlt, X, dX, span, tmp, cols, vec, rows, buf = kb
        forward(x, thT, ip, fp, act, X, dX, span, tmp, rows, buf, phi)
        batch_law(x, xd, xd_dot, phi, gains, e, u)
        theta_bar = gains[THETA_BAR]
        hg = h * gains[GAMMA]
        kan_batch_gather_near(thT, theta_bar, vec, cols)
        backward(hg, e, thT, ip, X, dX, span, dlt, vec)
        end(thT, ip, X, span, dlt, theta_bar, hg, vec, cols)

    return lb_step


_lb_step = lb_step_with(kan_batch_forward, kan_batch_backward_add, _exact_end)
_lb_step_screen = lb_step_with(kan_batch_forward_screen, kan_batch_backward_add_screen, _screen_end)


@step_kernel
def kan_batch_lb_step(x, xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi):
    """:func:`lbkan_fmu.lyapunov.lb_step` (KAN) for every candidate of a block; updates ``thT``.

    Call :func:`kan_batch_norm_sync` before the first step (and every few
    hundred steps, to keep the norm estimates' error bounds tight).

    Parameters
    ----------
    x : ndarray, shape (n, C)
        Each candidate's measured state.
    xd, xd_dot : ndarray, shape (n,)
        Desired state and its derivative (shared by all candidates).
    thT : ndarray, shape (p, C)
        ``θ̂_k`` on entry, ``θ̂_{k+1}`` on return.
    ip, fp, gains, h
        As for ``lb_step``.
    kb : KanBlock
        The block arrays (:func:`kan_batch_arrays`).
    e, u, phi : ndarray, shape (n, C)
        Outputs: tracking error, control input and ``Φ̂(x_k, θ̂_k)``.
    """
    _lb_step(x, xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi)


@step_kernel
def kan_batch_lb_step_screen(x, xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi):
    """:func:`kan_batch_lb_step` with :func:`kan_batch_forward_screen`, :func:`kan_batch_backward_add_screen`
    and the end at the ball from the estimates (:func:`_screen_end`): the search's screening loop."""
    _lb_step_screen(x, xd, xd_dot, thT, ip, fp, gains, h, kb, e, u, phi)
