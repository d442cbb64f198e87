"""Batched compiled Lb-LSTM step: one control sample for a block of ``C`` parameter vectors at once.

:func:`lstm_batch_lb_step` is :func:`lbkan_fmu.lyapunov.lb_step` for ``kind = LSTM``
applied to each column of ``thT`` (p, C) and of the recurrent state
``state`` (2U, C), candidate index innermost as in
:mod:`lbkan_fmu.networks.kan_batch`.  Each lane gives the numbers of
:mod:`lbkan_fmu.networks.lstm_kernels`, bit for bit: the four gate sums of a
unit in one pass over ``ζ`` in the same order from the same ``0.0``, the same
libm ``exp`` and ``tanh`` one lane at a time, the same products for the
backward factors, no ``fastmath``.  Back-propagation and update run in one
pass (``(W_h[:U] e)`` is summed from the weights before they move), and the
reassociated ``dot`` sums of ``lb_step`` are replaced by a bounded estimate
of ``‖θ̂‖²`` with an exact redo near the ball, as for the DNN
(:mod:`lbkan_fmu.networks.dnn_batch`, :mod:`lbkan_fmu.networks.kan_batch_norm`).
The estimate needs ``θ̂ᵀΦ̂'ᵀe = eᵀΦ̂ + Σ_{q,u} d_{q,u} z_{q,u}`` and
``‖Φ̂'ᵀe‖² = ‖[h; 1]‖² ‖e‖² + ‖ζ‖² Σ_{q,u} d_{q,u}²`` with ``z`` the gate
pre-activations and ``d_{q,u} = (W_h[:U] e)_u k_{q,u}``.

Arrays of a block (:func:`lstm_batch_arrays`; ``m = n + U + 1``): ``zt``
(m, C) the inputs ``ζ = [x; ĥ; 1]``; ``ha`` (U + 1, C) ``[h; 1]``; ``cn``
(U, C) the new cell state; ``z``, ``kq`` (4U, C) gate pre-activations and
backward factors (gate-major, as in the per-sample ``work``); ``dh`` (U, C);
``gl``, ``cols`` (C, p); ``vec`` (8, C).  ``state`` (2U, C) ``[ĥ; ĉ]`` per lane
is the caller's, zero at the start of a run.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu import screen_math as sm
from lbkan_fmu.jit import inline_kernel, kernel
from lbkan_fmu.law import GAMMA, THETA_BAR
from lbkan_fmu.networks.kan_batch_norm import (V_DD, V_G2, V_NEAR, V_T1, V_TG, batch_law, batch_norm_finish,
                                               block_records, dense_batch_redo, kan_batch_gather_near)
from lbkan_fmu.networks.lstm_kernels import sigmoid


LstmBlock, LstmBlockScreen = block_records(
    "LstmBlock", "zt ha cn z kq dh gl cols vec",
    "The arrays of one LSTM block (module docstring), the record :func:`lstm_batch_lb_step` takes.", __name__)


def forward_with(sigmoid, tanh):
    """The body of :func:`lstm_batch_forward` with the gates' ``sigmoid`` and ``tanh`` (inlined scalar kernels:
    the C library's, or :func:`lbkan_fmu.screen_math.sigmoid`, :func:`~lbkan_fmu.screen_math.tanh` for the
    screening loop)."""

    @inline_kernel
    def body(x, thT, state, ip, zt, ha, cn, z, kq, phi):
        n, U = ip[0], ip[1]
        m = n + U + 1
        gs = m * U
        C = thT.shape[1]
        for r in range(n):
            for c in range(C):
                zt[r, c] = x[r, c]
        for u in range(U):
            for c in range(C):
                zt[n + u, c] = state[u, c]
        for c in range(C):
            zt[n + U, c] = 1.0
        for u in range(U):
            bf = u * m
            zf, zi, zo, zc = z[u], z[U + u], z[2 * U + u], z[3 * U + u]
            z[u::U] = 0.0                           # the four gates' rows of unit u
            for r in range(m):
                for c in range(C):
                    zz = zt[r, c]
                    zf[c] += thT[bf + r, c] * zz
                    zi[c] += thT[gs + bf + r, c] * zz
                    zo[c] += thT[2 * gs + bf + r, c] * zz
                    zc[c] += thT[3 * gs + bf + r, c] * zz
            for c in range(C):                        # the C library's: one lane at a time; lstm_forward's expressions
                f = sigmoid(zf[c])
                i = sigmoid(zi[c])
                o = sigmoid(zo[c])
                cs = tanh(zc[c])
                c_prev = state[U + u, c]
                cc = f * c_prev + i * cs
                tc = tanh(cc)
                ha[u, c] = o * tc
                cn[u, c] = cc
                dc = o * (1.0 - tc * tc)
                kq[u, c] = dc * c_prev * f * (1.0 - f)
                kq[U + u, c] = dc * cs * i * (1.0 - i)
                kq[2 * U + u, c] = tc * o * (1.0 - o)
                kq[3 * U + u, c] = dc * i * (1.0 - cs * cs)
        for c in range(C):
            ha[U, c] = 1.0
        ho = 4 * gs
        for j in range(n):
            base = ho + j * (U + 1)
            for c in range(C):
                phi[j, c] = 0.0
            for r in range(U + 1):
                for c in range(C):
                    phi[j, c] += thT[base + r, c] * ha[r, c]

    return body


_lstm_batch_forward = forward_with(sigmoid, sm.libm_tanh)
_lstm_batch_forward_screen = forward_with(sm.sigmoid, sm.tanh)


@kernel
def lstm_batch_forward(x, thT, state, ip, zt, ha, cn, z, kq, phi):
    """``phi[:, c] = Φ̂(x[:, c], thT[:, c]; state[:, c])`` for every lane; fills the block arrays.

    Parameters
    ----------
    x : ndarray, shape (n, C)
    thT : ndarray, shape (p, C)
    state : ndarray, shape (2U, C)
        ``[ĥ; ĉ]`` of every lane, read only.
    ip : ndarray
        Packed architecture (:mod:`lbkan_fmu.networks.lstm_kernels`).
    zt, ha, cn, z, kq : ndarray
        Block arrays (module docstring).
    phi : ndarray, shape (n, C)
    """
    _lstm_batch_forward(x, thT, state, ip, zt, ha, cn, z, kq, phi)


@kernel
def lstm_batch_forward_screen(x, thT, state, ip, zt, ha, cn, z, kq, phi):
    """:func:`lstm_batch_forward` with :func:`lbkan_fmu.screen_math.sigmoid` and :func:`~lbkan_fmu.screen_math.tanh`
    (the search's screening loop, :mod:`cosim.loop.screen_lanes`): within their ulp bounds, not bit for bit."""
    _lstm_batch_forward_screen(x, thT, state, ip, zt, ha, cn, z, kq, phi)


@kernel
def lstm_batch_backward_add(alpha, e, thT, ip, zt, ha, z, kq, dh, phi, vec):
    """Back-propagate ``e`` (n, C) and take the step ``thT += α Φ̂'ᵀe`` in one pass over ``θ̂``.

    Fills ``dh = W_h[:U] e`` (from the weights before the step, as
    :func:`~lbkan_fmu.networks.lstm_kernels.lstm_vjp` sums it) and the estimate
    inputs ``vec[V_TG]``, ``vec[V_G2]`` (module docstring).  Each weight gets
    ``α g`` with ``g`` the product ``lstm_vjp`` forms.
    """
    n, U = ip[0], ip[1]
    m = n + U + 1
    gs = m * U
    ho = 4 * gs
    C = thT.shape[1]
    tg, g2, dd, zz2 = vec[V_TG], vec[V_G2], vec[V_DD], vec[V_T1]
    tg[:] = 0.0
    dd[:] = 0.0
    zz2[:] = 0.0
    g2[:] = 0.0
    for u in range(U):
        for c in range(C):
            dh[u, c] = 0.0
        for j in range(n):
            for c in range(C):
                dh[u, c] += thT[ho + j * (U + 1) + u, c] * e[j, c]
    for j in range(n):                            # the read-out W_h: g = [h; 1] e_j
        base = ho + j * (U + 1)
        for c in range(C):
            dd[c] += e[j, c] * e[j, c]
            tg[c] += e[j, c] * phi[j, c]
        for r in range(U + 1):
            for c in range(C):
                thT[base + r, c] += alpha * (ha[r, c] * e[j, c])
    for r in range(U + 1):
        for c in range(C):
            zz2[c] += ha[r, c] * ha[r, c]
    for c in range(C):
        g2[c] = zz2[c] * dd[c]
        zz2[c] = 0.0
        dd[c] = 0.0
    for r in range(m):
        for c in range(C):
            zz2[c] += zt[r, c] * zt[r, c]
    for u in range(U):                            # the gates: g = ζ (dh_u k_{q,u})
        for q in range(4):
            base = q * gs + u * m
            k = kq[q * U + u]
            for c in range(C):
                d = dh[u, c] * k[c]
                dd[c] += d * d
                tg[c] += d * z[q * U + u, c]
            for r in range(m):
                for c in range(C):
                    thT[base + r, c] += alpha * (zt[r, c] * (dh[u, c] * k[c]))
    for c in range(C):
        g2[c] += zz2[c] * dd[c]


@kernel
def lstm_lane_vjp(ip, zt, ha, kq, dh, e, c, g):
    """``g = Φ̂'ᵀe`` (p,) of lane ``c`` from the kept block arrays, entry for entry as ``lstm_vjp``."""
    n, U = ip[0], ip[1]
    m = n + U + 1
    gs = m * U
    ho = 4 * gs
    for j in range(n):
        base = ho + j * (U + 1)
        for r in range(U + 1):
            g[base + r] = ha[r, c] * e[j, c]
    for u in range(U):
        for q in range(4):
            d = dh[u, c] * kq[q * U + u, c]
            base = q * gs + u * m
            for r in range(m):
                g[base + r] = zt[r, c] * d


def lb_step_with(forward):
    """The body of :func:`lstm_batch_lb_step` with the forward pass ``forward`` (a kernel of
    :func:`lstm_batch_forward`'s signature), inlined where it is called."""

    @inline_kernel
    def body(x, xd, xd_dot, thT, state, ip, gains, h, nb, e, u, phi):
        zt, ha, cn, z, kq, dh, gl, cols, vec = nb
        forward(x, thT, state, ip, zt, ha, cn, z, kq, phi)
        batch_law(x, xd, xd_dot, phi, gains, e, u)
        theta_bar = gains[THETA_BAR]
        hg = h * gains[GAMMA]
        kan_batch_gather_near(thT, theta_bar, vec, cols)
        lstm_batch_backward_add(hg, e, thT, ip, zt, ha, z, kq, dh, phi, vec)
        flag = vec[V_NEAR]
        for c in range(thT.shape[1]):
            if flag[c] != 0.0:
                lstm_lane_vjp(ip, zt, ha, kq, dh, e, c, gl[c])
        dense_batch_redo(gl, theta_bar, hg, vec, cols)
        batch_norm_finish(thT, theta_bar, hg, vec, cols)
        U = ip[1]
        for r in range(U):                            # lstm_commit: [ĥ; ĉ] ← [h; c]
            for c in range(thT.shape[1]):
                state[r, c] = ha[r, c]
                state[U + r, c] = cn[r, c]

    return body


_lstm_batch_lb_step = lb_step_with(lstm_batch_forward)
_lstm_batch_lb_step_screen = lb_step_with(lstm_batch_forward_screen)


@kernel
def lstm_batch_lb_step(x, xd, xd_dot, thT, state, ip, gains, h, nb, e, u, phi):
    """:func:`lbkan_fmu.lyapunov.lb_step` (LSTM) for every candidate of a block; updates ``thT`` and ``state``.

    Call :func:`~lbkan_fmu.networks.kan_batch_norm.kan_batch_norm_sync` before
    the first step (and every few hundred steps).

    Parameters
    ----------
    x, xd, xd_dot, thT, gains, h, e, u, phi
        As for :func:`lbkan_fmu.networks.kan_batch.kan_batch_lb_step`.
    state : ndarray, shape (2U, C)
        ``[ĥ; ĉ]`` per lane, carried to the next step.
    ip : ndarray
        Packed architecture (:mod:`lbkan_fmu.networks.lstm_kernels`).
    nb : LstmBlock
        Block arrays (:func:`lstm_batch_arrays`).
    """
    _lstm_batch_lb_step(x, xd, xd_dot, thT, state, ip, gains, h, nb, e, u, phi)


@kernel
def lstm_batch_lb_step_screen(x, xd, xd_dot, thT, state, ip, gains, h, nb, e, u, phi):
    """:func:`lstm_batch_lb_step` with :func:`lstm_batch_forward_screen` (the search's screening loop)."""
    _lstm_batch_lb_step_screen(x, xd, xd_dot, thT, state, ip, gains, h, nb, e, u, phi)


@kernel
def lstm_batch_arrays(ip, n_cand):
    """Zeroed scratch of one block of ``n_cand`` candidates: a :class:`LstmBlock`."""
    n, U = ip[0], ip[1]
    m = n + U + 1
    p = 4 * m * U + (U + 1) * n
    C = n_cand
    return LstmBlock(np.zeros((m, C)), np.zeros((U + 1, C)), np.zeros((U, C)), np.zeros((4 * U, C)),
                     np.zeros((4 * U, C)), np.zeros((U, C)), np.zeros((C, p)), np.zeros((C, p)), np.zeros((8, C)))
