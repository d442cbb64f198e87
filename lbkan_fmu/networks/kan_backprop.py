"""Compiled KAN back-propagation: ``θᵀ Φ̂'ᵀ e``, the deltas and the update ``θ += α Φ̂'ᵀ e``.

The layout is :mod:`lbkan_fmu.networks.kan_kernels`'s (its module docstring);
these kernels run after :func:`~lbkan_fmu.networks.kan_kernels.kan_forward`
at the same ``θ``, on the features it cached in ``work``.  ``Φ̂'ᵀ e`` is the
closed form ``Ψ̂'_lᵀ e = vec(δ_{l+1} X_lᵀ)`` evaluated right to left
(``δ_{L+1} = e``, ``δ_l = Ξ_lᵀ δ_{l+1}``), touching only the SiLU and the
``k + 1`` live B-splines of each node.
"""

from __future__ import annotations

from lbkan_fmu.jit import inline_kernel, ix, step_kernel
from lbkan_fmu.networks.kan_kernels import delta_base

@inline_kernel
def _backward_layout(ip):
    """``(L, k, M1, slot, dlt)`` of the backward kernels: layers, spline order, parameters per edge
    ``G + k + 1``, work slots per node input, start of the deltas in ``work``."""
    k = ip[2]
    return ip[0], k, ip[1] + k + 1, 3 + 2 * (k + 1), delta_base(ip)


@step_kernel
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


@step_kernel
def kan_backward_add(e, alpha, theta, ip, fp, work):
    """:func:`kan_backward` and then :func:`kan_add_vjp` (``θ += α Φ̂'ᵀ e``) in one pass over ``θ``.

    Each entry is read for the back-propagation before it is given its
    update, the very operations of the two calls, so ``θ`` and the deltas
    are bitwise theirs — except the deltas of the first layer's inputs,
    which nothing reads and the cubic code does not form.  Only for an
    update that does not depend on ``θᵀ Φ̂'ᵀ e`` (the projection is known to
    be inactive); returns 0.
    """
    return _backward(e, theta, ip, work, alpha, True)


@inline_kernel
def _backward(e, theta, ip, work, alpha, add):
    """The body of :func:`kan_backward`, with the update of :func:`kan_add_vjp` fused in when ``add``.

    ``add`` is a constant of the caller: the branches on it fold away.
    """
    if ip[2] == 3:
        return _backward_cubic(e, theta, ip, work, alpha, add)
    return _backward_any(e, theta, ip, work, alpha, add)


@inline_kernel
def _backward_any(e, theta, ip, work, alpha, add):
    """:func:`_backward` for any spline degree: one feature's sum after the other."""
    L, k, M1, slot, dlt, toff, a_off, c_off, d_out = _backward_start(e, ip, work)
    tg = 0.0
    for l in range(L - 1, -1, -1):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d_in = dlt + a_off
        for i in range(n_in):
            c = c_off + i * slot
            base = toff + i * M1 * n_out
            col0 = base + (1 + int(work[c])) * n_out
            # Σ_j θ δ_j per feature gives both δ_in (with the feature
            # derivatives) and θᵀg (with the feature values).  With ``add``
            # each entry gets its update right after it is read.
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
        d_out, toff, a_off, c_off = _layer_below(ip, l, d_in, d_out, toff, a_off, c_off)
    return tg


@inline_kernel
def _backward_start(e, ip, work):
    """``(L, k, M1, slot, dlt)`` (:func:`_backward_layout`) and ``(toff, a_off, c_off, d_out)`` of the last
    layer, its output deltas set to ``e``: what both forms of the backward pass start from."""
    L, k, M1, slot, dlt = _backward_layout(ip)
    toff = a_off = c_off = 0
    for l in range(L - 1):
        toff += ip[3 + l] * M1 * ip[4 + l]
        a_off += ip[3 + l]
        c_off += ip[3 + l] * slot
    d_out = dlt + a_off + ip[2 + L]
    for j in range(ip[3 + L]):
        work[d_out + j] = e[j]
    return L, k, M1, slot, dlt, toff, a_off, c_off, d_out


@inline_kernel
def _layer_below(ip, l, d_in, d_out, toff, a_off, c_off):
    """The offsets of layer ``l − 1`` after layer ``l`` of the backward pass (unchanged at ``l = 0``)."""
    if l == 0:
        return d_out, toff, a_off, c_off
    L, k, M1, slot, dlt = _backward_layout(ip)
    return d_in, toff - ip[2 + l] * M1 * ip[3 + l], a_off - ip[2 + l], c_off - ip[2 + l] * slot


@inline_kernel
def _backward_cubic(e, theta, ip, work, alpha, add):
    """:func:`_backward` for ``k = 3`` (five features a node), the same sums in the same order.

    A node's five sums ``Σ_j θ δ_j`` run side by side over ``j`` (five
    independent chains instead of five in a row), the updates after them in
    a loop of their own (a node's entries are distinct, so each is still
    read before it changes, and the loop vectorises).  With ``add``, the
    deltas of the first layer's inputs, which nothing reads, are not formed.
    """
    L, k, M1, slot, dlt, toff, a_off, c_off, d_out = _backward_start(e, ip, work)
    tg = 0.0
    for l in range(L - 1, -1, -1):
        n_in, n_out, d_in = ip[3 + l], ip[4 + l], dlt + a_off
        for i in range(n_in):
            c = ix(c_off + i * slot)
            p0 = ix(toff + i * M1 * n_out)            # the SiLU's column, then the four B-splines'
            p1 = p0 + ix((1 + int(work[c])) * n_out)
            p2 = p1 + ix(n_out)
            p3 = p2 + ix(n_out)
            p4 = p3 + ix(n_out)
            if l > 0 or not add:
                s0 = s1 = s2 = s3 = s4 = 0.0
                for j in range(n_out):
                    d = work[ix(d_out + j)]
                    s0 += theta[p0 + ix(j)] * d
                    s1 += theta[p1 + ix(j)] * d
                    s2 += theta[p2 + ix(j)] * d
                    s3 += theta[p3 + ix(j)] * d
                    s4 += theta[p4 + ix(j)] * d
                acc = s0 * work[c + ix(2)]
                acc += s1 * work[c + ix(7)]
                acc += s2 * work[c + ix(8)]
                acc += s3 * work[c + ix(9)]
                acc += s4 * work[c + ix(10)]
                work[ix(d_in + i)] = acc
                if not add:
                    tg += s0 * work[c + ix(1)]
                    tg += s1 * work[c + ix(3)]
                    tg += s2 * work[c + ix(4)]
                    tg += s3 * work[c + ix(5)]
                    tg += s4 * work[c + ix(6)]
            if add:
                b0, b1, b2 = alpha * work[c + ix(1)], alpha * work[c + ix(3)], alpha * work[c + ix(4)]
                b3, b4 = alpha * work[c + ix(5)], alpha * work[c + ix(6)]
                for j in range(n_out):
                    d = work[ix(d_out + j)]
                    theta[p0 + ix(j)] = theta[p0 + ix(j)] + d * b0
                    theta[p1 + ix(j)] = theta[p1 + ix(j)] + d * b1
                    theta[p2 + ix(j)] = theta[p2 + ix(j)] + d * b2
                    theta[p3 + ix(j)] = theta[p3 + ix(j)] + d * b3
                    theta[p4 + ix(j)] = theta[p4 + ix(j)] + d * b4
        d_out, toff, a_off, c_off = _layer_below(ip, l, d_in, d_out, toff, a_off, c_off)
    return tg


@step_kernel
def kan_add_vjp(alpha, target, ip, fp, work):
    """``target += α Φ̂'ᵀ e`` touching only the non-zeros (after :func:`kan_backward`).

    Block ``l`` of ``Φ̂'ᵀ e`` is ``vec(δ_{l+1} X_lᵀ)``: entry ``(j, c)`` is
    ``δ_{l+1,j} X_{l,c}``, non-zero only for the SiLU feature and the
    ``k + 1`` B-splines of each node's span.
    """
    if ip[2] == 3:
        _add_vjp(alpha, target, ip, work, 3)        # k a constant: the span loop unrolls
    else:
        _add_vjp(alpha, target, ip, work, ip[2])


@inline_kernel
def _add_vjp(alpha, target, ip, work, k):
    """The body of :func:`kan_add_vjp` for spline degree ``k``."""
    L, M1, slot, dlt = ip[0], ip[1] + k + 1, 3 + 2 * (k + 1), delta_base(ip)
    toff = a_off = c_off = 0
    for l in range(L):
        n_in, n_out = ip[3 + l], ip[4 + l]
        d_out = dlt + a_off + n_in
        for i in range(n_in):
            c = ix(c_off + i * slot)
            p = ix(toff + i * M1 * n_out)
            b = alpha * work[c + ix(1)]
            for j in range(n_out):
                target[p + ix(j)] += work[ix(d_out + j)] * b
            p += ix((1 + int(work[c])) * n_out)
            for r in range(k + 1):
                v = alpha * work[c + ix(3 + r)]
                for j in range(n_out):
                    target[p + ix(j)] += work[ix(d_out + j)] * v
                p += ix(n_out)
        toff += n_in * M1 * n_out
        a_off += n_in
        c_off += n_in * slot


@step_kernel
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
