"""Compiled Lb-DNN kernels: forward pass and the product ``Φ̂'ᵀ e`` (docs/method.md §4).

Pure functions of packed arrays, so they run inside any compiled loop (the
controller's step, the fused fast path, the Monte Carlo batch).  The packing
is done once, in :mod:`lbkan_fmu.networks.dnn`:

``ip`` (int64) = ``[L, n_0, …, n_L]`` (``L`` weight matrices, input width
first); ``fp`` (float64) is empty (a ``tanh`` network has no real-valued
hyper-parameters).

Network (Patil et al. 2022): ``φ_0 = [x; 1]``, ``φ_j = [tanh(V_{j−1}ᵀ φ_{j−1}); 1]``
for ``j = 1 … L−1`` and ``Φ̂ = V_{L−1}ᵀ φ_{L−1}``, with ``V_j`` of shape
``(n_j + 1, n_{j+1})``.  Parameter layout: ``θ = [vec(V_0); …; vec(V_{L−1})]``,
``vec`` stacking columns, so entry ``(r, c)`` of ``V_j`` sits at
``offset_j + c (n_j + 1) + r``: the weights feeding one output are contiguous,
which is what every inner loop below runs over.

``work`` holds the augmented activations ``φ_0 … φ_{L−1}`` back to back
(``S = Σ_j (n_j + 1)`` entries), then two buffers of ``max_j n_j`` entries
that the backward pass uses in turn for the deltas.  ``tanh' = 1 − tanh²`` is
recovered from the cached ``φ_j``, so nothing else needs storing.

The vector–Jacobian product is the closed form
``(∂Φ̂/∂vec(V_j))ᵀ e = vec(φ_j δ_{j+1}ᵀ)`` with ``δ_L = e`` and
``δ_j = Σ'_jᵀ V_j δ_{j+1}`` (``Σ'_j = [diag(tanh'(·)); 0]``), evaluated from
the output back: reverse accumulation, ``O(p)``, never forming the
Jacobian.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import kernel


@kernel
def dnn_work_size(ip):
    """Length of the float64 work array the kernels need."""
    L = ip[0]
    total = 0
    widest = 0
    for j in range(L):
        total += ip[1 + j] + 1
    for j in range(L + 1):
        widest = max(widest, ip[1 + j])
    return total + 2 * widest


@kernel
def dnn_forward(x, theta, ip, fp, work, out):
    """``out = Φ̂(x, θ)``; caches the activations in ``work`` for :func:`dnn_vjp`.

    Parameters
    ----------
    x : ndarray, shape (n_0,)
        The input, ``φ_0`` without its bias entry.
    theta : ndarray, shape (num_params,)
        ``[vec(V_0); …; vec(V_{L−1})]`` (module docstring).
    ip, fp : ndarray
        Packed architecture (module docstring).
    work : ndarray, shape (dnn_work_size(ip),)
        Output: ``φ_0 … φ_{L−1}`` back to back.
    out : ndarray, shape (n_L,)
    """
    L = ip[0]
    n0 = ip[1]
    for r in range(n0):
        work[r] = x[r]
    work[n0] = 1.0
    po = 0          # start of φ_j in work
    toff = 0        # start of vec(V_j) in theta
    for j in range(L):
        m, n_out = ip[1 + j] + 1, ip[2 + j]
        pn = po + m
        for c in range(n_out):
            base = toff + c * m
            acc = 0.0
            for r in range(m):
                acc += theta[base + r] * work[po + r]
            if j < L - 1:
                work[pn + c] = np.tanh(acc)
            else:
                out[c] = acc
        if j < L - 1:
            work[pn + n_out] = 1.0
        po = pn
        toff += m * n_out


@kernel
def dnn_vjp(e, theta, ip, fp, work, g):
    """``g = Φ̂'(x, θ)ᵀ e`` for the ``x`` of the last :func:`dnn_forward` call.

    Parameters
    ----------
    e : ndarray, shape (n_L,)
    theta, ip, fp : ndarray
        As for :func:`dnn_forward`.
    work : ndarray
        The work array filled by :func:`dnn_forward` at the same ``θ``.
    g : ndarray, shape (num_params,)
        Output.
    """
    L = ip[0]
    po = 0
    toff = 0
    widest = 0
    for j in range(L + 1):
        widest = max(widest, ip[1 + j])
    for j in range(L - 1):          # offsets of the last layer
        po += ip[1 + j] + 1
        toff += (ip[1 + j] + 1) * ip[2 + j]
    d_out = po + ip[L] + 1          # the two delta buffers follow φ_{L−1}
    d_in = d_out + widest
    for c in range(ip[1 + L]):
        work[d_out + c] = e[c]
    for j in range(L - 1, -1, -1):
        n_in, n_out = ip[1 + j], ip[2 + j]
        m = n_in + 1
        if j > 0:
            for r in range(n_in):
                work[d_in + r] = 0.0
        for c in range(n_out):
            d = work[d_out + c]
            base = toff + c * m
            # Column c of vec(φ_j δᵀ), and V_j δ accumulated column by column so
            # both loops run over contiguous θ.
            for r in range(m):
                g[base + r] = work[po + r] * d
            if j > 0:
                for r in range(n_in):
                    work[d_in + r] += theta[base + r] * d
        if j > 0:
            # Σ'_jᵀ: tanh' from the cached activations; the bias row is dropped.
            for r in range(n_in):
                a = work[po + r]
                work[d_in + r] *= 1.0 - a * a
            d_out, d_in = d_in, d_out
            po -= ip[j] + 1
            toff -= (ip[j] + 1) * n_in
