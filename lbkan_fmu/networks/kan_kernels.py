"""Compiled KAN kernels: the packed layout and the forward pass (docs/method.md §2).

Everything here is a pure function of packed arrays so that it can run inside
any compiled loop (the controller's step, the fused fast path, the Monte Carlo
batch).  The packing is done once, in :mod:`lbkan_fmu.networks.kan`:

``ip`` (int64) = ``[L, G, k, n_1, …, n_{L+1}]``;
``fp`` (float64) = ``[a_1, h_1, a_2, h_2, …]`` (grid start and knot spacing
per layer).

Parameter layout: layer ``l`` holds ``θ_l ∈ R^{n_{l+1} × n_l(M+1)}`` and the
global vector is ``[vec(θ_1); …]`` with ``vec`` stacking columns.  Column
``c = i(M+1) + m`` of ``θ_l`` multiplies feature ``m`` of input ``i``
(``m = 0`` SiLU, ``m = 1 … M`` the B-splines), so entry ``(j, c)`` sits at
``offset_l + c·n_{l+1} + j``: for a fixed feature the ``n_{l+1}`` outputs are
contiguous, which is what the inner loops below run over.

Only the ``k + 1`` B-splines of the current knot span are non-zero, so the
forward pass costs ``O(Σ n_l n_{l+1} (k + 2))`` instead of
``O(Σ n_l n_{l+1} (M + 1))``, and so does the vector–Jacobian product, which is
the closed form ``Ψ̂'_lᵀ e = Λ_lᵀ (Ξ_L ⋯ Ξ_{l+1})ᵀ e = vec(δ_{l+1} X_lᵀ)``
evaluated right to left (``δ_{L+1} = e``, ``δ_l = Ξ_lᵀ δ_{l+1}``), in
:mod:`lbkan_fmu.networks.kan_backprop`.
"""

from __future__ import annotations

import numpy as np
from lbkan_fmu.jit import inline_kernel, ix, kernel, step_kernel

from lbkan_fmu.networks.bspline import local_basis


@inline_kernel
def silu(x):
    """``b(x) = x / (1 + e^{-x})`` and its derivative."""
    sig = 1.0 / (1.0 + np.exp(-x))
    return x * sig, sig * (1.0 + x * (1.0 - sig))


@inline_kernel
def _cache_size(ip):
    """Length of the feature cache at the start of ``work``: one slot per node of layers 1 … L."""
    slot = 3 + 2 * (ip[2] + 1)
    total = 0
    for l in range(ip[0]):
        total += ip[3 + l] * slot
    return total


@inline_kernel
def _n_activations(ip):
    """Σ n_l over all L + 1 layers: the length of the activation (and of the delta) region."""
    total = 0
    for l in range(ip[0] + 1):
        total += ip[3 + l]
    return total


@inline_kernel
def delta_base(ip):
    """Start of the delta region in ``work`` (after the feature cache and the activations)."""
    return _cache_size(ip) + _n_activations(ip)


@kernel
def kan_work_size(ip):
    """Length of the float64 work array the kernels need: cache, activations, deltas."""
    return delta_base(ip) + _n_activations(ip)


@step_kernel
def kan_forward(x, theta, ip, fp, work, out):
    """``out = Φ̂(x, θ)``; caches each node's features in ``work`` for the back-propagation
    (:mod:`lbkan_fmu.networks.kan_backprop`).

    Parameters
    ----------
    x : ndarray, shape (n_1,)
    theta : ndarray, shape (num_params,)
    ip, fp : ndarray
        Packed architecture (module docstring).
    work : ndarray, shape (kan_work_size(ip),)
    out : ndarray, shape (n_{L+1},)
    """
    if ip[2] == 3:
        # The paper's cubic splines with k a constant: the span loops unroll and
        # the basis takes its closed form without a test.  Same operations.
        _forward(x, theta, ip, fp, work, out, 3)
    else:
        _forward(x, theta, ip, fp, work, out, ip[2])


@inline_kernel
def _forward(x, theta, ip, fp, work, out, k):
    """The body of :func:`kan_forward` for spline degree ``k``."""
    L, G = ip[0], ip[1]
    M1 = G + k + 1
    slot = 3 + 2 * (k + 1)
    act = _cache_size(ip)
    for i in range(ip[3]):
        work[act + i] = x[i]
    cache = 0
    toff = 0
    for l in range(L):
        n_in, n_out = ip[3 + l], ip[4 + l]
        lo, hh = fp[2 * l], fp[2 * l + 1]
        # Features of every input node first: they are shared by its n_out edges.
        for i in range(n_in):
            c = cache + i * slot
            eta = work[act + i]
            b, db = silu(eta)
            work[c] = local_basis(eta, lo, hh, G, k, work, c + 3)
            work[c + 1] = b
            work[c + 2] = db
        # Then each output's sum in a register, over the inputs and their
        # features in the order (input, SiLU, B-splines): one chain per output.
        # Outputs go four at a time (their θ entries are contiguous for a
        # feature): four chains side by side, which the compiler packs into
        # one vector register, each output's sum in its own order.
        a_out = act + n_in
        n4 = n_out - n_out % 4
        for j in range(0, n4, 4):
            a0 = a1 = a2 = a3 = 0.0
            for i in range(n_in):
                c = ix(cache + i * slot)
                p = ix(toff + i * M1 * n_out + j)
                v = work[c + ix(1)]
                a0 += theta[p] * v
                a1 += theta[p + ix(1)] * v
                a2 += theta[p + ix(2)] * v
                a3 += theta[p + ix(3)] * v
                p += ix((1 + int(work[c])) * n_out)
                for r in range(k + 1):
                    v = work[c + ix(3 + r)]
                    a0 += theta[p] * v
                    a1 += theta[p + ix(1)] * v
                    a2 += theta[p + ix(2)] * v
                    a3 += theta[p + ix(3)] * v
                    p += ix(n_out)
            work[a_out + j] = a0
            work[a_out + j + 1] = a1
            work[a_out + j + 2] = a2
            work[a_out + j + 3] = a3
        for j in range(n4, n_out):
            acc = 0.0
            for i in range(n_in):
                c = ix(cache + i * slot)
                p = ix(toff + i * M1 * n_out + j)
                acc += theta[p] * work[c + ix(1)]
                p += ix((1 + int(work[c])) * n_out)
                for r in range(k + 1):
                    acc += theta[p] * work[c + ix(3 + r)]
                    p += ix(n_out)
            work[a_out + j] = acc
        cache += n_in * slot
        act += n_in
        toff += n_in * M1 * n_out
    for j in range(ip[3 + L]):
        out[j] = work[act + j]


@step_kernel
def kan_track_ranges(ip, work, ranges):
    """Widen ``ranges`` (2, n_nodes) to the node inputs of the last :func:`kan_forward`.

    Nodes are the inputs of layers 1 … L in order (layer 1's are the state);
    ``ranges[0]`` holds the running minima and ``ranges[1]`` the maxima.
    They show which part of each edge's grid the run actually visited.
    """
    act = _cache_size(ip)
    for q in range(ranges.shape[1]):
        v = work[act + q]
        if v < ranges[0, q]:
            ranges[0, q] = v
        if v > ranges[1, q]:
            ranges[1, q] = v
