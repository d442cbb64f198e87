"""Compiled Lb-LSTM kernels: one LSTM cell, its forward pass and ``Φ̂'ᵀ e`` (docs/method.md §4).

Pure functions of packed arrays, like :mod:`lbkan_fmu.networks.kan_kernels`.  The
packing is done once, in :mod:`lbkan_fmu.networks.lstm`:

``ip`` (int64) = ``[n, U]`` (state dimension and number of units), or ``[n, U, n_out]`` when the
output width differs from the input's (the second-order law's ``ζ`` in, ``n_out`` positions out);
``fp`` (float64) is empty.

Cell (Griffis et al. 2023), with ``ζ = [x; ĥ; 1]`` of length ``m = n + U + 1``
and ``(ĥ, ĉ)`` the hidden and cell states of the previous control step::

    f = σ(W_fᵀ ζ),  i = σ(W_iᵀ ζ),  o = σ(W_oᵀ ζ),  c* = tanh(W_cᵀ ζ)
    c = f ⊙ ĉ + i ⊙ c*,   h = o ⊙ tanh(c),   Φ̂ = W_hᵀ [h; 1]

Parameter layout: ``θ = [vec(W_f); vec(W_i); vec(W_o); vec(W_c); vec(W_h)]``,
``vec`` stacking columns, with the gate matrices of shape ``(m, U)`` and
``W_h`` of shape ``(U + 1, n)``.  Entry ``(r, u)`` of gate ``q`` (0 f, 1 i,
2 o, 3 c) sits at ``q m U + u m + r``, entry ``(r, j)`` of ``W_h`` at
``4 m U + j (U + 1) + r``: the weights feeding one unit (one output) are
contiguous, which is what the inner loops run over.

State layout (the controller's ``state`` array, length ``2U``):
``[ĥ; ĉ]``.  The forward pass reads it and writes the new ``(h, c)`` into
``work``; :func:`lstm_commit` copies them back once the step is done.

``work`` holds ``[h; 1]`` (``U + 1``), ``c`` (``U``), ``ζ`` (``m``), then the
four per-unit factors ``k_q = ∂h_u/∂z_{q,u}`` (``4U``, gate-major) with
``z_q = W_qᵀ ζ``, computed in the forward pass so that the backward pass is
pure multiply–adds.  The Jacobian holds ``ĥ, ĉ`` fixed (no back-propagation
through time), so ``(∂Φ̂/∂vec(W_q))ᵀ e = vec(ζ (k_q ⊙ W_h[:U] e)ᵀ)`` and
``(∂Φ̂/∂vec(W_h))ᵀ e = vec([h; 1] eᵀ)``; ``ĉ`` enters only through ``k_f``, a
copy taken by the forward pass, so the result does not depend on whether
:func:`lstm_commit` has already run.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import inline_kernel, kernel


@inline_kernel
def sigmoid(z):
    """Logistic ``1 / (1 + e^{−z})`` (0 at −inf, no overflow trap)."""
    return 1.0 / (1.0 + np.exp(-z))


@kernel
def lstm_work_size(ip):
    """Length of the float64 work array the kernels need."""
    n, U = ip[0], ip[1]
    return (n + U + 1) + (U + 1) + U + 4 * U


@kernel
def lstm_forward(x, theta, state, ip, fp, work, out):
    """``out = Φ̂(x, θ; ĥ, ĉ)``; the new ``(h, c)`` and the backward factors go to ``work``.

    Parameters
    ----------
    x : ndarray, shape (n,)
    theta : ndarray, shape (num_params,)
    state : ndarray, shape (2U,)
        ``[ĥ; ĉ]``, read only.
    ip, fp : ndarray
        Packed architecture (module docstring).
    work : ndarray, shape (lstm_work_size(ip),)
    out : ndarray, shape (n,)
    """
    n, U = ip[0], ip[1]
    no = ip[2] if ip.shape[0] > 2 else n        # output width
    m = n + U + 1
    gs = m * U                  # size of one gate matrix
    # [h; 1] and c first, at offsets that do not depend on n, so that
    # lstm_commit needs only the state's length.
    ha = 0
    cn = U + 1
    zt = 2 * U + 1              # ζ
    kk = zt + m                 # k_f, k_i, k_o, k_c
    for r in range(n):
        work[zt + r] = x[r]
    for u in range(U):
        work[zt + n + u] = state[u]
    work[zt + n + U] = 1.0
    for u in range(U):
        bf = u * m
        zf = 0.0
        zi = 0.0
        zo = 0.0
        zc = 0.0
        # The four gates of a unit in one pass over ζ: four contiguous streams.
        for r in range(m):
            z = work[zt + r]
            zf += theta[bf + r] * z
            zi += theta[gs + bf + r] * z
            zo += theta[2 * gs + bf + r] * z
            zc += theta[3 * gs + bf + r] * z
        f = sigmoid(zf)
        i = sigmoid(zi)
        o = sigmoid(zo)
        cs = np.tanh(zc)
        c_prev = state[U + u]
        c = f * c_prev + i * cs
        tc = np.tanh(c)
        work[ha + u] = o * tc
        work[cn + u] = c
        dc = o * (1.0 - tc * tc)           # ∂h/∂c
        work[kk + u] = dc * c_prev * f * (1.0 - f)
        work[kk + U + u] = dc * cs * i * (1.0 - i)
        work[kk + 2 * U + u] = tc * o * (1.0 - o)
        work[kk + 3 * U + u] = dc * i * (1.0 - cs * cs)
    work[ha + U] = 1.0
    ho = 4 * gs
    for j in range(no):
        base = ho + j * (U + 1)
        acc = 0.0
        for r in range(U + 1):
            acc += theta[base + r] * work[ha + r]
        out[j] = acc


@kernel
def lstm_vjp(e, theta, state, ip, fp, work, g):
    """``g = Φ̂'ᵀ e`` (``ĥ, ĉ`` held fixed) at the point of the last :func:`lstm_forward`.

    Parameters
    ----------
    e : ndarray, shape (n,)
    theta, ip, fp : ndarray
        As for :func:`lstm_forward`.
    state : ndarray, shape (2U,)
        Unused (the forward pass cached what is needed); part of the ABI.
    work : ndarray
        The work array filled by :func:`lstm_forward` at the same ``θ``.
    g : ndarray, shape (num_params,)
        Output.
    """
    n, U = ip[0], ip[1]
    no = ip[2] if ip.shape[0] > 2 else n
    m = n + U + 1
    gs = m * U
    ha = 0
    zt = 2 * U + 1
    kk = zt + m
    ho = 4 * gs
    for j in range(no):
        base = ho + j * (U + 1)
        ej = e[j]
        for r in range(U + 1):
            g[base + r] = work[ha + r] * ej
    for u in range(U):
        dh = 0.0                            # (W_h[:U] e)_u
        for j in range(no):
            dh += theta[ho + j * (U + 1) + u] * e[j]
        for q in range(4):
            d = dh * work[kk + q * U + u]
            base = q * gs + u * m
            for r in range(m):
                g[base + r] = work[zt + r] * d


@kernel
def lstm_commit(state, work):
    """``[ĥ; ĉ] ← [h; c]`` from the last :func:`lstm_forward`, for the next step."""
    U = state.shape[0] // 2
    for u in range(U):
        state[u] = work[u]              # h (work starts with [h; 1], then c)
        state[U + u] = work[U + 1 + u]
