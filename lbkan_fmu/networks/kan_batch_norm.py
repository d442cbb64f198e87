"""The ``‖θ̂‖²`` estimates of a block of candidates and the exact redo near the ball.

Shared by the batched kernels of every network (:mod:`lbkan_fmu.networks.kan_batch`,
:mod:`~lbkan_fmu.networks.dnn_batch`, :mod:`~lbkan_fmu.networks.lstm_batch`).

``lb_step`` sums ``θ̂ᵀθ̂`` with a vectorised, reassociated loop
(:func:`~lbkan_fmu.law.dot`) whose rounding no other order reproduces, and
near the ball ``‖θ̂‖ = θ̄`` the projection and the rescale switch on that
rounding (a flip changes ``θ̂`` at ``O((hγ)²)``).  Away from the ball the
value is not used.  So every candidate carries a running estimate of
``‖θ̂‖²`` with a rigorous error bound (advanced in closed form from
``θ̂ᵀΦ̂'ᵀe`` and ``‖Φ̂'ᵀe‖²``, re-summed now and then by
:func:`kan_batch_norm_sync`); a candidate that may be within ``NEAR`` of the
ball has its column copied out (:func:`kan_batch_gather_near`) and its
update redone by the very kernels ``lb_step`` uses (:func:`kan_batch_finish`).

The DNN and the LSTM form ``Φ̂'ᵀe`` densely and ``lb_step`` sums ``θ̂ᵀΦ̂'ᵀe``
with ``dot`` as well, so their redo (:func:`dense_batch_redo`) takes the
lane's whole ``Φ̂'ᵀe`` (rebuilt by the network) and both reductions from
``dot``; the KAN's ``θ̂ᵀΦ̂'ᵀe`` is the batched back-propagation's own, exact sum.

Arrays as in :mod:`lbkan_fmu.networks.kan_batch`: ``thT`` (p, C), ``X``
(n_nodes, M+1, C), ``span`` (n_nodes, 2), ``dlt`` (n_act, C), ``cols``
(C, p), ``vec`` (8, C) with rows ``V_*``.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.law import K_E, K_S, TINY, dot, projection_coefficient, rescale_to_ball, scale

#: Safety band: a candidate whose ``‖θ̂‖²`` may be above ``θ̄²(1 − NEAR)`` gets
#: the exact reduction.  It covers the difference between the exact sum and
#: ``dot``'s rounded one (at most about ``p·2⁻⁵³`` relatively).
NEAR = 1e-9

#: Rows of ``vec``: ``θ̂ᵀΦ̂'ᵀe``; estimate of ``‖θ̂‖²`` and its error bound;
#: ``‖Φ̂'ᵀe‖²``; the near-the-ball flag; scratch (the networks' backward passes,
#: then :func:`batch_norm_finish`'s list of lanes in ``V_T1``).
V_TG, V_N2, V_ERR, V_G2, V_NEAR, V_T1, V_T2, V_DD = range(8)


def block_records(name: str, fields: str, doc: str, module: str):
    """A network's block record and its screening twin, ``(record, twin)``.

    ``record`` is a namedtuple of the block's arrays (``fields``, names separated by spaces) in
    ``module``; ``twin`` (``name + "Screen"``) a subclass with the same fields, whose type picks the
    network's ``*_screen`` kernels in the search's block loops
    (:func:`cosim.loop.search_lanes.batch_lb_step`) when numba compiles them.
    """
    record = namedtuple(name, fields, module=module)
    record.__doc__ = doc
    twin_doc = (f"A :class:`{name}` stepped by the network's screening kernels: the record's type picks them "
                "in the search's block loops (:func:`cosim.loop.search_lanes.batch_lb_step`).")
    twin = type(f"{name}Screen", (record,), {"__slots__": (), "__doc__": twin_doc, "__module__": module})
    return record, twin


@inline_kernel
def _rel_rounding(p):
    """Relative error bound of one ``‖θ̂‖²`` update or sum of ``p`` terms (generous)."""
    return 4.0 * (p + 64) * 2.0 ** -53


@step_kernel
def kan_batch_norm_sync(thT, vec):
    """Re-sum the ``‖θ̂‖²`` estimates (any order) and reset their error bounds."""
    C = thT.shape[1]
    n2, err = vec[V_N2], vec[V_ERR]
    for c in range(C):
        n2[c] = 0.0
    for r in range(thT.shape[0]):
        for c in range(C):
            n2[c] += thT[r, c] * thT[r, c]
    rel = _rel_rounding(thT.shape[0])
    for c in range(C):
        err[c] = rel * n2[c]


@step_kernel
def kan_batch_gather_near(thT, theta_bar, vec, cols):
    """Copy ``θ̂_k`` of every candidate that may be on the ball into ``cols[c]`` (C, p); flag it.

    Only these can have a non-zero projection coefficient (``dot(θ̂, θ̂) ≥ θ̄²``).
    """
    near = theta_bar * theta_bar * (1.0 - NEAR)
    n2, err, flag = vec[V_N2], vec[V_ERR], vec[V_NEAR]
    for c in range(thT.shape[1]):
        flag[c] = 1.0 if n2[c] + err[c] >= near else 0.0
        if flag[c] != 0.0:
            for r in range(thT.shape[0]):
                cols[c, r] = thT[r, c]


@inline_kernel
def _lane_add(alpha, col, ip, X, span, dlt, c):
    """``col += α Φ̂'ᵀe`` for candidate ``c`` alone, as kan_add_vjp adds it.

    Zero features are skipped: adding ``δ·0`` changes no value (kan_add_vjp
    adds it only inside the active window, the dense pass everywhere).
    """
    L, G, k = ip[0], ip[1], ip[2]
    M1 = G + k + 1
    a_off = 0
    toff = 0
    for l in range(L):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d0 = a_off + n_in
        for i in range(n_in):
            base = toff + i * M1 * n_out
            for q in range(M1):
                if (q == 0 or span[a_off + i, 0] <= q <= span[a_off + i, 1]) and X[a_off + i, q, c] != 0.0:
                    b = alpha * X[a_off + i, q, c]
                    for j in range(n_out):
                        col[base + q * n_out + j] += dlt[d0 + j, c] * b
        toff += n_in * M1 * n_out
        a_off += n_in


@step_kernel
def kan_batch_finish(thT, ip, X, span, dlt, theta_bar, hg, vec, cols):
    """Complete ``lb_step``'s update after :func:`kan_batch_backward_add`, and the norm estimates.

    Candidates flagged by :func:`kan_batch_gather_near` are redone on their
    copy with the very kernels of ``lb_step`` — ``dot``, the projection
    coefficient, ``scale``, the sparse update, ``rescale_to_ball``; then
    :func:`batch_norm_finish`.
    """
    tg, flag = vec[V_TG], vec[V_NEAR]
    for c in range(thT.shape[1]):
        if flag[c] != 0.0:
            col = cols[c]
            coef = projection_coefficient(dot(col, col), tg[c], theta_bar)
            if coef != 0.0:
                scale(col, 1.0 - hg * coef)
            _lane_add(hg, col, ip, X, span, dlt, c)
            changed = rescale_to_ball(col, theta_bar) == theta_bar or coef != 0.0
            flag[c] = 2.0 if changed else 1.0


@step_kernel
def dense_batch_redo(gl, theta_bar, hg, vec, cols):
    """:func:`lbkan_fmu.lyapunov.lb_update` for a dense ``Φ̂'ᵀe`` on each lane flagged by :func:`kan_batch_gather_near`.

    ``cols[c]`` (p,) holds the lane's ``θ̂_k``, ``gl[c]`` (p,) its ``Φ̂'ᵀe``;
    the same kernels in the same order as ``lb_update`` (``dot`` for
    ``θ̂ᵀg`` and ``‖θ̂‖²``, the coefficient, ``scale``, the add, the
    rescale).  Marks the lane 2 if that changed anything against the fused
    pass (projection or rescale active), else 1; then call :func:`batch_norm_finish`.
    """
    flag = vec[V_NEAR]
    for c in range(cols.shape[0]):
        if flag[c] != 0.0:
            col, g = cols[c], gl[c]
            tg = dot(col, g)
            coef = projection_coefficient(dot(col, col), tg, theta_bar)
            if coef != 0.0:
                scale(col, 1.0 - hg * coef)
            for i in range(col.shape[0]):
                col[i] += hg * g[i]
            changed = rescale_to_ball(col, theta_bar) == theta_bar or coef != 0.0
            flag[c] = 2.0 if changed else 1.0


@inline_kernel
def batch_law(x, xd, xd_dot, phi, gains, e, u):
    """``e = x − xd`` and the control law of :func:`lbkan_fmu.law.control_law`, term for term, on every lane.

    ``x``, ``phi``, ``e``, ``u`` (n, C); ``xd``, ``xd_dot`` (n,), shared.
    """
    k_e, k_s = gains[K_E], gains[K_S]
    for i in range(x.shape[0]):
        for c in range(x.shape[1]):
            e[i, c] = x[i, c] - xd[i]
            u[i, c] = -phi[i, c] - k_e * e[i, c] - k_s * np.sign(e[i, c]) + xd_dot[i]


@step_kernel
def batch_norm_finish(thT, theta_bar, hg, vec, cols):
    """The norm estimates after a block's step, and the copy-back of the lanes redone exactly.

    On entry ``thT`` holds ``θ̂ + hγ Φ̂'ᵀe`` in every lane (the fused pass) and
    ``vec[V_NEAR]`` is 0 for a lane left to it, 1 or 2 for a lane the network
    redid exactly in ``cols[c]`` (2: the redo changed something, so it is
    copied back).  For the others the projection coefficient was 0 and
    ``‖θ̂‖²`` advances in closed form, ``‖θ̂ + hγg‖² = ‖θ̂‖² + 2hγ θ̂ᵀg +
    (hγ)²‖g‖²`` (from ``vec[V_TG]``, ``vec[V_G2]``, in any rounding); one that
    may now be at ``θ̄`` goes through ``rescale_to_ball`` too.
    """
    C, p = thT.shape[1], thT.shape[0]
    near = theta_bar * theta_bar * (1.0 - NEAR)
    tg, n2, err, g2, flag = vec[V_TG], vec[V_N2], vec[V_ERR], vec[V_G2], vec[V_NEAR]
    # The lanes to copy back, as exact float indices in a scratch row (this
    # kernel makes no arrays, :data:`lbkan_fmu.jit.step_kernel`): testing
    # every lane's flag for each of the p rows instead ran on most steps once
    # lanes sit on the ball, 5 % of a 32-lane, 30-s block's instructions.
    lanes = vec[V_T1]
    rel = _rel_rounding(p)
    n_copy = 0
    for c in range(C):
        if flag[c] == 0.0:
            scale_ = np.sqrt(n2[c]) + hg * np.sqrt(g2[c])       # bounds every term of the sum
            n2[c] = n2[c] + 2.0 * hg * tg[c] + hg * hg * g2[c]
            err[c] = err[c] + rel * scale_ * scale_
            if not (n2[c] + err[c] >= near or not np.isfinite(n2[c])):
                continue
            for r in range(p):                               # crossed into the band
                cols[c, r] = thT[r, c]
            changed = rescale_to_ball(cols[c], theta_bar) == theta_bar
        else:
            changed = flag[c] == 2.0
        n2[c] = dot(cols[c], cols[c])
        err[c] = rel * n2[c]
        flag[c] = 0.0                                        # the copy-back reads ``lanes``, not the flag
        if changed:
            lanes[n_copy] = c
            n_copy += 1
    if n_copy == 0:
        return
    # Row by row for all of them: each row of thT is touched once.
    for r in range(p):
        for q in range(n_copy):
            c = int(lanes[q])
            thT[r, c] = cols[c, r]


@step_kernel
def screen_ball_finish(thT, theta_bar, hg, vec, cols):
    """The projection and the rescale of the screening step, from the estimates, in one pass over the rows.

    The screening loop's replacement for :func:`kan_batch_finish` and :func:`batch_norm_finish`, which
    redo a lane near the ball with ``lb_step``'s kernels on its copy (two sums over ``θ̂``, the scale,
    the sparse add, the rescale's sum and scale, the copy back): about a tenth of a 60-s screening
    block.  On entry ``thT`` holds ``θ̂' = θ̂ + hγ g`` in every lane (the fused pass),
    ``vec[V_TG] = θ̂ᵀg``, ``vec[V_G2] = ‖g‖²``, ``vec[V_N2]`` the estimate of ``‖θ̂‖²``, and, for a lane
    :func:`kan_batch_gather_near` flagged, ``cols[c]`` its ``θ̂``.  The projection coefficient ``c``
    comes from the estimate; ``lb_step``'s ``rescale(s θ̂ + hγ g)`` (``s = 1 − hγc``) is
    ``f (θ̂' − hγc θ̂)`` with ``f = min(1, θ̄ / ‖s θ̂ + hγ g‖)`` and that norm in closed form
    (``s²‖θ̂‖² + 2s hγ θ̂ᵀg + (hγ)²‖g‖²``); a lane not flagged has ``c = 0``.  Only the lanes with
    ``c ≠ 0`` or ``f ≠ 1`` are touched, row by row (entries below :data:`lbkan_fmu.law.TINY`
    flushed, as :func:`lbkan_fmu.law.scale`).  The same update in other roundings, and with the
    estimate where ``lb_step`` sums ``‖θ̂‖²``: not bit for bit (a lane on the ball may take the
    projection a step earlier or later), within the screening tolerance
    (:data:`cosim.studies.screening.DELTAS`).  Uses ``vec[V_T1]``, ``vec[V_T2]``, ``vec[V_DD]``
    (the lanes touched, their ``f`` and ``hγc``).
    """
    C, p = thT.shape[1], thT.shape[0]
    tb2 = theta_bar * theta_bar
    tg, n2, err, g2, flag = vec[V_TG], vec[V_N2], vec[V_ERR], vec[V_G2], vec[V_NEAR]
    lanes, factor, shift = vec[V_T1], vec[V_T2], vec[V_DD]
    rel = _rel_rounding(p)
    n_touch = 0
    for c in range(C):
        coef = projection_coefficient(n2[c], tg[c], theta_bar) if flag[c] != 0.0 else 0.0
        s = 1.0 - hg * coef
        bound = s * np.sqrt(n2[c]) + hg * np.sqrt(g2[c])        # bounds every term of the sum
        m2 = s * s * n2[c] + 2.0 * s * hg * tg[c] + hg * hg * g2[c]
        f = theta_bar / np.sqrt(m2) if m2 > tb2 else 1.0
        n2[c] = f * f * m2
        err[c] = f * f * (s * s * err[c] + rel * bound * bound)
        flag[c] = 0.0
        if (coef != 0.0 or f != 1.0) and np.isfinite(f * coef):
            lanes[n_touch] = c
            factor[n_touch] = f
            shift[n_touch] = hg * coef
            n_touch += 1
    if n_touch == 0:
        return
    for r in range(p):                                       # each row of thT touched once
        for q in range(n_touch):
            c = int(lanes[q])
            v = factor[q] * (thT[r, c] - shift[q] * cols[c, r]) if shift[q] != 0.0 else factor[q] * thT[r, c]
            thT[r, c] = v if abs(v) >= TINY else 0.0
