"""Batched compiled Lb-DNN step: one control sample for a block of ``C`` parameter vectors at once.

:func:`dnn_batch_lb_step` is :func:`lbkan_fmu.lyapunov.lb_step` for ``kind = DNN``
applied to each column of ``thT`` (p, C), with the candidate index innermost
and contiguous in every array so that the loops over candidates are straight
SIMD loops, as in :mod:`lbkan_fmu.networks.kan_batch`.  Each lane gives the
numbers of :mod:`lbkan_fmu.networks.dnn_kernels`, bit for bit:

* every sum of :func:`~lbkan_fmu.networks.dnn_kernels.dnn_forward` and
  :func:`~lbkan_fmu.networks.dnn_kernels.dnn_vjp` runs in the same order,
  starting from the same ``0.0``, with no ``fastmath`` (a lane rounds like
  the scalar code); ``tanh`` is the same libm call, one per lane;
* back-propagation and update in one pass: each weight is read for the
  delta and then given its ``hγ (φ δ)``, which is the whole update
  wherever the projection and the rescale are inactive;
* ``θ̂ᵀΦ̂'ᵀe`` and ``‖θ̂‖²`` — reassociated ``dot`` sums in ``lb_step`` —
  only where they matter: :mod:`lbkan_fmu.networks.kan_batch_norm` keeps a
  bounded estimate of ``‖θ̂‖²`` per lane, and a lane that may be on the
  ball gets its ``Φ̂'ᵀe`` rebuilt densely (:func:`dnn_lane_vjp`) and its
  update redone by ``lb_step``'s own kernels.  The estimate needs
  ``θ̂ᵀΦ̂'ᵀe = Σ_j δ_{j+1}ᵀ z_{j+1}`` (``z`` the pre-activations, kept by the
  forward pass) and ``‖Φ̂'ᵀe‖² = Σ_j ‖φ_j‖² ‖δ_{j+1}‖²``, in any rounding.

Arrays of a block (:func:`dnn_batch_arrays`; ``S = Σ_{j<L} (n_j + 1)``,
``N = Σ_{j≥1} n_j``): ``act`` (S, C) the augmented activations ``φ_j`` as
in the per-sample ``work``; ``pre``, ``dlt`` (N, C) each layer's outputs
before ``tanh`` and their deltas (layer ``j``'s outputs at ``o_j = Σ_{i≤j} n_i − n_0``);
``gl``, ``cols`` (C, p) a lane's ``Φ̂'ᵀe`` and ``θ̂_k`` for the redo;
``vec`` (8, C) per-lane scalars (rows ``V_*`` of ``kan_batch_norm``).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu import screen_math as sm
from lbkan_fmu.jit import inline_kernel, kernel
from lbkan_fmu.law import GAMMA, THETA_BAR
from lbkan_fmu.networks.kan_batch_norm import (V_DD, V_G2, V_NEAR, V_T1, V_TG, batch_law, batch_norm_finish,
                                               block_records, dense_batch_redo, kan_batch_gather_near)


DnnBlock, DnnBlockScreen = block_records(
    "DnnBlock", "act pre dlt gl cols vec",
    "The arrays of one DNN block (module docstring), the record :func:`dnn_batch_lb_step` takes.", __name__)


def forward_with(tanh):
    """The body of :func:`dnn_batch_forward` with the hidden layers' activation ``tanh`` (an inlined scalar
    kernel: the C library's, or :func:`lbkan_fmu.screen_math.tanh` for the screening loop)."""

    @inline_kernel
    def body(x, thT, ip, act, pre, phi):
        L, n0 = ip[0], ip[1]
        C = thT.shape[1]
        for r in range(n0):
            for c in range(C):
                act[r, c] = x[r, c]
        for c in range(C):
            act[n0, c] = 1.0
        po = 0
        toff = 0
        oo = 0
        for j in range(L):
            m, n_out = ip[1 + j] + 1, ip[2 + j]
            pn = po + m
            for o in range(n_out):
                base = toff + o * m
                q = oo + o
                for c in range(C):
                    pre[q, c] = 0.0
                for r in range(m):
                    for c in range(C):
                        pre[q, c] += thT[base + r, c] * act[po + r, c]
                if j < L - 1:
                    for c in range(C):                    # the C library's: one call per lane
                        act[pn + o, c] = tanh(pre[q, c])
                else:
                    for c in range(C):
                        phi[o, c] = pre[q, c]
            if j < L - 1:
                for c in range(C):
                    act[pn + n_out, c] = 1.0
            po = pn
            toff += m * n_out
            oo += n_out

    return body


_dnn_batch_forward = forward_with(sm.libm_tanh)
_dnn_batch_forward_screen = forward_with(sm.tanh)


@kernel
def dnn_batch_forward(x, thT, ip, act, pre, phi):
    """``phi[:, c] = Φ̂(x[:, c], thT[:, c])`` for every lane; fills ``act`` and ``pre``.

    Parameters
    ----------
    x : ndarray, shape (n_0, C)
    thT : ndarray, shape (p, C)
    ip : ndarray
        Packed architecture (:mod:`lbkan_fmu.networks.dnn_kernels`).
    act, pre : ndarray
        Block arrays (module docstring).
    phi : ndarray, shape (n_L, C)
    """
    _dnn_batch_forward(x, thT, ip, act, pre, phi)


@kernel
def dnn_batch_forward_screen(x, thT, ip, act, pre, phi):
    """:func:`dnn_batch_forward` with :func:`lbkan_fmu.screen_math.tanh` (the search's screening loop,
    :mod:`cosim.loop.screen_lanes`): within its ulp bound, not bit for bit."""
    _dnn_batch_forward_screen(x, thT, ip, act, pre, phi)


@kernel
def dnn_batch_backward_add(alpha, e, thT, ip, act, pre, dlt, vec):
    """Back-propagate ``e`` (n_L, C) and take the step ``thT += α Φ̂'ᵀe`` in one pass over ``θ̂``.

    Fills ``dlt`` (every layer's deltas, kept for :func:`dnn_lane_vjp`) and
    the estimate inputs ``vec[V_TG] ≈ θ̂ᵀΦ̂'ᵀe`` (of the θ̂ before the step),
    ``vec[V_G2] ≈ ‖Φ̂'ᵀe‖²``.  The delta sums run as in
    :func:`~lbkan_fmu.networks.dnn_kernels.dnn_vjp`, and each weight gets
    ``α (φ δ)`` after it has been read, as ``lb_step``'s add gives it.
    """
    L = ip[0]
    C = thT.shape[1]
    tg, g2, dd, ph2 = vec[V_TG], vec[V_G2], vec[V_DD], vec[V_T1]
    po = 0
    toff = 0
    oo = 0
    for j in range(L - 1):              # offsets of the last layer
        po += ip[1 + j] + 1
        toff += (ip[1 + j] + 1) * ip[2 + j]
        oo += ip[2 + j]
    for o in range(ip[1 + L]):
        for c in range(C):
            dlt[oo + o, c] = e[o, c]
    for c in range(C):
        tg[c] = 0.0
        g2[c] = 0.0
    for j in range(L - 1, -1, -1):
        n_in, n_out = ip[1 + j], ip[2 + j]
        m = n_in + 1
        di = oo - n_in                  # δ_j: the outputs of layer j − 1
        for c in range(C):
            dd[c] = 0.0
            ph2[c] = 0.0
        for o in range(n_out):
            for c in range(C):
                dd[c] += dlt[oo + o, c] * dlt[oo + o, c]
                tg[c] += dlt[oo + o, c] * pre[oo + o, c]
        for r in range(m):
            for c in range(C):
                ph2[c] += act[po + r, c] * act[po + r, c]
        for c in range(C):
            g2[c] += ph2[c] * dd[c]
        if j > 0:
            for r in range(n_in):
                for c in range(C):
                    dlt[di + r, c] = 0.0
        for o in range(n_out):
            base = toff + o * m
            q = oo + o
            if j > 0:
                for r in range(n_in):
                    for c in range(C):
                        th = thT[base + r, c]
                        dlt[di + r, c] += th * dlt[q, c]
                        thT[base + r, c] = th + alpha * (act[po + r, c] * dlt[q, c])
                for c in range(C):              # the bias row (no delta behind it)
                    thT[base + n_in, c] += alpha * (act[po + n_in, c] * dlt[q, c])
            else:
                for r in range(m):
                    for c in range(C):
                        thT[base + r, c] += alpha * (act[po + r, c] * dlt[q, c])
        if j > 0:
            # Σ'_jᵀ: tanh' from the cached activations, as dnn_vjp.
            for r in range(n_in):
                for c in range(C):
                    a = act[po + r, c]
                    dlt[di + r, c] *= 1.0 - a * a
            po -= ip[j] + 1
            toff -= (ip[j] + 1) * n_in
            oo = di


@kernel
def dnn_lane_vjp(ip, act, dlt, c, g):
    """``g = Φ̂'ᵀe`` (p,) of lane ``c`` from the kept activations and deltas, entry for entry as ``dnn_vjp``."""
    L = ip[0]
    po = 0
    toff = 0
    oo = 0
    for j in range(L):
        m, n_out = ip[1 + j] + 1, ip[2 + j]
        for o in range(n_out):
            d = dlt[oo + o, c]
            base = toff + o * m
            for r in range(m):
                g[base + r] = act[po + r, c] * d
        po += m
        toff += m * n_out
        oo += n_out


def lb_step_with(forward):
    """The body of :func:`dnn_batch_lb_step` with the forward pass ``forward`` (a kernel of
    :func:`dnn_batch_forward`'s signature), inlined where it is called."""

    @inline_kernel
    def body(x, xd, xd_dot, thT, ip, gains, h, nb, e, u, phi):
        act, pre, dlt, gl, cols, vec = nb
        forward(x, thT, ip, act, pre, phi)
        batch_law(x, xd, xd_dot, phi, gains, e, u)
        theta_bar = gains[THETA_BAR]
        hg = h * gains[GAMMA]
        kan_batch_gather_near(thT, theta_bar, vec, cols)
        dnn_batch_backward_add(hg, e, thT, ip, act, pre, dlt, vec)
        flag = vec[V_NEAR]
        for c in range(thT.shape[1]):
            if flag[c] != 0.0:
                dnn_lane_vjp(ip, act, dlt, c, gl[c])
        dense_batch_redo(gl, theta_bar, hg, vec, cols)
        batch_norm_finish(thT, theta_bar, hg, vec, cols)

    return body


_dnn_batch_lb_step = lb_step_with(dnn_batch_forward)
_dnn_batch_lb_step_screen = lb_step_with(dnn_batch_forward_screen)


@kernel
def dnn_batch_lb_step(x, xd, xd_dot, thT, ip, gains, h, nb, e, u, phi):
    """:func:`lbkan_fmu.lyapunov.lb_step` (DNN) for every candidate of a block; updates ``thT``.

    Call :func:`~lbkan_fmu.networks.kan_batch_norm.kan_batch_norm_sync` before
    the first step (and every few hundred steps, to keep the norm estimates'
    error bounds tight).

    Parameters
    ----------
    x, xd, xd_dot, thT, gains, h, e, u, phi
        As for :func:`lbkan_fmu.networks.kan_batch.kan_batch_lb_step`.
    ip : ndarray
        Packed architecture (:mod:`lbkan_fmu.networks.dnn_kernels`).
    nb : DnnBlock
        Block arrays (:func:`dnn_batch_arrays`).
    """
    _dnn_batch_lb_step(x, xd, xd_dot, thT, ip, gains, h, nb, e, u, phi)


@kernel
def dnn_batch_lb_step_screen(x, xd, xd_dot, thT, ip, gains, h, nb, e, u, phi):
    """:func:`dnn_batch_lb_step` with :func:`dnn_batch_forward_screen` (the search's screening loop)."""
    _dnn_batch_lb_step_screen(x, xd, xd_dot, thT, ip, gains, h, nb, e, u, phi)


@kernel
def dnn_batch_arrays(ip, n_cand):
    """Zeroed scratch of one block of ``n_cand`` candidates: a :class:`DnnBlock`."""
    L = ip[0]
    S = 0
    N = 0
    p = 0
    for j in range(L):
        S += ip[1 + j] + 1
        N += ip[2 + j]
        p += (ip[1 + j] + 1) * ip[2 + j]
    return DnnBlock(np.zeros((S, n_cand)), np.zeros((N, n_cand)), np.zeros((N, n_cand)), np.zeros((n_cand, p)),
                    np.zeros((n_cand, p)), np.zeros((8, n_cand)))
