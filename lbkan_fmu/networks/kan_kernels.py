"""Compiled KAN kernels: forward pass and the product ``Φ̂'ᵀ e`` (docs/method.md §2).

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
evaluated right to left (``δ_{L+1} = e``, ``δ_l = Ξ_lᵀ δ_{l+1}``).
"""

from __future__ import annotations

import numpy as np
from lbkan_fmu.jit import inline_kernel, kernel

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
def _delta_base(ip):
    """Start of the delta region in ``work`` (after the feature cache and the activations)."""
    return _cache_size(ip) + _n_activations(ip)


@kernel
def kan_work_size(ip):
    """Length of the float64 work array the kernels need: cache, activations, deltas."""
    return _delta_base(ip) + _n_activations(ip)


@kernel
def kan_forward(x, theta, ip, fp, work, out):
    """``out = Φ̂(x, θ)``; caches each node's features in ``work`` for :func:`kan_vjp`.

    Parameters
    ----------
    x : ndarray, shape (n_1,)
    theta : ndarray, shape (num_params,)
    ip, fp : ndarray
        Packed architecture (module docstring).
    work : ndarray, shape (kan_work_size(ip),)
    out : ndarray, shape (n_{L+1},)
    """
    L, G, k = ip[0], ip[1], ip[2]
    M = G + k
    M1 = M + 1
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
        # features in the order (input, SiLU, B-splines): one chain per output
        # instead of a load-add-store of every output per feature.
        a_out = act + n_in
        for j in range(n_out):
            acc = 0.0
            for i in range(n_in):
                c = cache + i * slot
                base = toff + i * M1 * n_out + j
                acc += theta[base] * work[c + 1]
                col = base + (1 + int(work[c])) * n_out
                for r in range(k + 1):
                    acc += theta[col + r * n_out] * work[c + 3 + r]
            work[a_out + j] = acc
        cache += n_in * slot
        act += n_in
        toff += n_in * M1 * n_out
    for j in range(ip[3 + L]):
        out[j] = work[act + j]


@kernel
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


@inline_kernel
def _backward_layout(ip):
    """``(L, k, M1, slot, dlt)`` of the backward kernels: layers, spline order, parameters per edge
    ``G + k + 1``, work slots per node input, start of the deltas in ``work``."""
    k = ip[2]
    return ip[0], k, ip[1] + k + 1, 3 + 2 * (k + 1), _delta_base(ip)


@kernel
def kan_backward(e, theta, ip, fp, work):
    """Back-propagate ``e``: the deltas ``δ_l = Ξ_lᵀ δ_{l+1}`` into ``work``; return ``θᵀ Φ̂'ᵀ e``.

    Together with :func:`kan_add_vjp` this is ``Φ̂'ᵀ e`` without a dense
    vector: the loop needs only ``θᵀ(Φ̂'ᵀ e)`` (for the projection) and the
    update ``θ += α Φ̂'ᵀ e``, whose non-zeros are the active features.

    Parameters
    ----------
    e : ndarray, shape (n_{L+1},)
    theta : ndarray, shape (num_params,)
    work : ndarray
        Filled by :func:`kan_forward` at the same ``θ``; deltas are added.

    Returns
    -------
    float
    """
    return _backward(e, theta, ip, work, 0.0, False)


@kernel
def kan_backward_add(e, alpha, theta, ip, fp, work):
    """:func:`kan_backward` and then :func:`kan_add_vjp` (``θ += α Φ̂'ᵀ e``) in one pass over ``θ``.

    Each entry is read for the back-propagation and then given its update,
    the very operations of the two calls in their order, so ``θ`` and the
    deltas are bitwise theirs.  Only for an update that does not depend on
    ``θᵀ Φ̂'ᵀ e`` (the projection
    is known to be inactive); returns 0.
    """
    return _backward(e, theta, ip, work, alpha, True)


@inline_kernel
def _backward(e, theta, ip, work, alpha, add):
    """The body of :func:`kan_backward`, with the update of :func:`kan_add_vjp` fused in when ``add``."""
    L, k, M1, slot, dlt = _backward_layout(ip)
    toff = a_off = c_off = 0
    for l in range(L - 1):          # offsets of the last layer
        toff += ip[3 + l] * M1 * ip[4 + l]
        a_off += ip[3 + l]
        c_off += ip[3 + l] * slot
    d_out = dlt + a_off + ip[2 + L]
    for j in range(ip[3 + L]):
        work[d_out + j] = e[j]
    tg = 0.0
    for l in range(L - 1, -1, -1):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d_in = dlt + a_off
        for i in range(n_in):
            c = c_off + i * slot
            base = toff + i * M1 * n_out
            col0 = base + (1 + int(work[c])) * n_out
            # Σ_j θ δ_j per feature gives both δ_in (with the feature
            # derivatives) and θᵀg (with the feature values).
            # With ``add`` each entry gets its update right after it is read (``add`` is a constant of the
            # caller: the branches fold away).
            s = 0.0
            b = alpha * work[c + 1]
            for j in range(n_out):
                t = theta[base + j]
                s += t * work[d_out + j]
                if add:
                    theta[base + j] = t + work[d_out + j] * b
            acc = s * work[c + 2]
            if not add:                 # θᵀΦ̂'ᵀe only where the caller needs it: a chain through the whole pass
                tg += s * work[c + 1]
            for r in range(k + 1):
                col = col0 + r * n_out
                s = 0.0
                v = alpha * work[c + 3 + r]
                for j in range(n_out):
                    t = theta[col + j]
                    s += t * work[d_out + j]
                    if add:
                        theta[col + j] = t + work[d_out + j] * v
                acc += s * work[c + 4 + k + r]
                if not add:
                    tg += s * work[c + 3 + r]
            work[d_in + i] = acc
        if l > 0:
            d_out = d_in
            toff -= ip[2 + l] * M1 * ip[3 + l]
            a_off -= ip[2 + l]
            c_off -= ip[2 + l] * slot
    return tg


@kernel
def kan_add_vjp(alpha, target, ip, fp, work):
    """``target += α Φ̂'ᵀ e`` touching only the non-zeros (after :func:`kan_backward`).

    Block ``l`` of ``Φ̂'ᵀ e`` is ``vec(δ_{l+1} X_lᵀ)``: entry ``(j, c)`` is
    ``δ_{l+1,j} X_{l,c}``, non-zero only for the SiLU feature and the
    ``k + 1`` B-splines of each node's span.
    """
    L, k, M1, slot, dlt = _backward_layout(ip)
    toff = a_off = c_off = 0
    for l in range(L):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d_out = dlt + a_off + n_in
        for i in range(n_in):
            c = c_off + i * slot
            base = toff + i * M1 * n_out
            col0 = base + (1 + int(work[c])) * n_out
            b = alpha * work[c + 1]
            for j in range(n_out):
                target[base + j] += work[d_out + j] * b
            for r in range(k + 1):
                v = alpha * work[c + 3 + r]
                col = col0 + r * n_out
                for j in range(n_out):
                    target[col + j] += work[d_out + j] * v
        toff += n_in * M1 * n_out
        a_off += n_in
        c_off += n_in * slot


@kernel
def kan_vjp(e, theta, ip, fp, work, g):
    """``g = Φ̂'(x, θ)ᵀ e`` as a dense vector, for the ``x`` of the last :func:`kan_forward`.

    Parameters
    ----------
    e : ndarray, shape (n_{L+1},)
    theta : ndarray, shape (num_params,)
    work : ndarray
        The work array filled by :func:`kan_forward` at the same ``θ``.
    g : ndarray, shape (num_params,)
        Output; entries of inactive B-splines are zero.
    """
    kan_backward(e, theta, ip, fp, work)
    g[:] = 0.0
    kan_add_vjp(1.0, g, ip, fp, work)
