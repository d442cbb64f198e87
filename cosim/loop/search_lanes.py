"""The compiled loops of the Monte Carlo search (:mod:`cosim.studies.init_search`).

:func:`kan_block_costs` advances a block of KAN candidates together through
the closed loop of :func:`cosim.loop.fused.fused_loop` (candidate index
innermost, :mod:`lbkan_fmu.networks.kan_batch`), keeping only each candidate's cost
``J``; :func:`serial_costs` runs candidates of any network one after the
other through the per-sample kernels.  Both release the GIL so that the
search can spread blocks over threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cosim.loop.fused import sinusoid_into
from lbkan_fmu.jit import inline_kernel
from lbkan_fmu.networks.kan_batch import V_ERR, V_N2, kan_batch_arrays, kan_batch_lb_step, kan_batch_norm_sync
from lbkan_fmu.lyapunov import lb_step
from plants.four_state import EULER, advance, drift

#: Steps between re-sums of the batched ``‖θ̂‖²`` estimates (keeps their error bounds tight).
SYNC_EVERY = 256

# Entry points called from worker threads: released GIL.
_loop_kernel = njit(cache=True, error_model="numpy", nogil=True)


@inline_kernel
def _drift_lanes(x, f, xs, fs):
    """``f[:, c] = drift(x[:, c])`` for every lane, through the plant's own kernel."""
    for c in range(x.shape[1]):
        for i in range(4):
            xs[i] = x[i, c]
        drift(xs, fs)
        for i in range(4):
            f[i, c] = fs[i]


@inline_kernel
def _advance_lanes(t, h, x, u, f, d_amp, d_freq, integrator, n_sub, k1, k2, k3, k4, xs, x1, f1):
    """:func:`plants.four_state.advance`, term for term, for every lane; ``f`` holds ``f(x)`` on entry.

    ``d(t)`` is computed once for all lanes and the given ``f(x_k)`` is the
    first stage's drift.
    """
    n, C = x.shape
    hs = h / n_sub
    for s in range(n_sub):
        ts = t + s * hs
        if s > 0:
            _drift_lanes(x, f, x1, f1)
        d = d_amp * np.cos(d_freq * ts)
        for i in range(n):
            for c in range(C):
                k1[i, c] = f[i, c] + u[i, c] + d
        if integrator == EULER:
            for i in range(n):
                for c in range(C):
                    x[i, c] += hs * k1[i, c]
            continue
        for i in range(n):
            for c in range(C):
                xs[i, c] = x[i, c] + hs / 2 * k1[i, c]
        _drift_lanes(xs, k2, x1, f1)
        d = d_amp * np.cos(d_freq * (ts + hs / 2))
        for i in range(n):
            for c in range(C):
                k2[i, c] = k2[i, c] + u[i, c] + d
                xs[i, c] = x[i, c] + hs / 2 * k2[i, c]
        _drift_lanes(xs, k3, x1, f1)
        for i in range(n):
            for c in range(C):
                k3[i, c] = k3[i, c] + u[i, c] + d
                xs[i, c] = x[i, c] + hs * k3[i, c]
        _drift_lanes(xs, k4, x1, f1)
        d = d_amp * np.cos(d_freq * (ts + hs))
        for i in range(n):
            for c in range(C):
                k4[i, c] = k4[i, c] + u[i, c] + d
                x[i, c] += hs / 6 * (k1[i, c] + 2 * k2[i, c] + 2 * k3[i, c] + k4[i, c])


@_loop_kernel
def kan_block_costs(thT, x0, t0, h, n_steps, ra, rb, rc, roff, d_amp, d_freq, integrator, n_sub, ip, fp, gains):
    """``J`` of each candidate of a block (KAN, built-in plant); ``thT`` (p, C) is advanced in place.

    :func:`cosim.loop.fused.fused_loop` with the per-candidate arrays widened
    to ``(·, C)`` and the reference computed once for all lanes.

    Returns
    -------
    ndarray, shape (C,)
        ``h Σ_k ‖f(x_k) − Φ̂_k‖²``, ``inf`` where the loop diverged.
    """
    n, C = x0.shape[0], thT.shape[1]
    act, dlt, X, dX, span, tmp, cols, vec = kan_batch_arrays(ip, C)
    x = np.empty((n, C))
    for i in range(n):
        for c in range(C):
            x[i, c] = x0[i]
    e, u, phi, f = np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.empty((n, C))
    k1, k2, k3, k4, xs = np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.empty((n, C))
    x1, f1 = np.empty(4), np.empty(4)
    xd, xd_dot = np.empty(n), np.empty(n)
    acc = np.zeros(C)
    alive = np.ones(C, dtype=np.bool_)
    for k in range(n_steps):
        t = t0 + k * h
        sinusoid_into(t, ra, rb, rc, roff, xd, xd_dot)
        if k % SYNC_EVERY == 0:
            kan_batch_norm_sync(thT, vec)
        kan_batch_lb_step(x, xd, xd_dot, thT, ip, fp, gains, h, act, dlt, X, dX, span, tmp, cols, vec, e, u, phi)
        _drift_lanes(x, f, x1, f1)
        for c in range(C):
            f2 = 0.0
            usum = 0.0
            for i in range(n):
                r = f[i, c] - phi[i, c]
                f2 += r * r
                usum += u[i, c]
            acc[c] += f2
            alive[c] = alive[c] and np.isfinite(usum)
        _advance_lanes(t, h, x, u, f, d_amp, d_freq, integrator, n_sub, k1, k2, k3, k4, xs, x1, f1)
        for c in range(C):
            sx = 0.0
            for i in range(n):
                sx += x[i, c]
            if not (alive[c] and np.isfinite(sx)):
                # Park a diverged lane at zero, so that non-finite or huge
                # values cannot slow the block down; its cost is inf.
                alive[c] = False
                for i in range(n):
                    x[i, c] = 0.0
                for r in range(thT.shape[0]):
                    thT[r, c] = 0.0
                vec[V_N2, c] = 0.0
                vec[V_ERR, c] = 0.0
    out = np.empty(C)
    for c in range(C):
        out[c] = h * acc[c] if alive[c] else np.inf
    return out


@_loop_kernel
def serial_costs(kind, thetas, x0, t0, h, n_steps, ra, rb, rc, roff, d_amp, d_freq, integrator, n_sub,
                 ip, fp, gains, state_size, work_size, n_nodes):
    """``J`` of each row of ``thetas`` (C, p), one candidate after the other, for any network kind.

    The loop of :func:`cosim.loop.fused.fused_loop` (same kernels, same order)
    keeping only the cost.  Returns shape (C,), ``inf`` where it diverged.
    """
    C, p = thetas.shape
    n = x0.shape[0]
    pad = 8
    arena = np.zeros(2 * p + work_size + 2 * pad)   # θ̂, g, work laid out as LyapunovController does
    theta, g, work = arena[:p], arena[p + pad:2 * p + pad], arena[2 * p + 2 * pad:]
    state = np.zeros(state_size)
    ranges = np.empty((2, n_nodes))
    x, e, u, phi, f = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    xd, xd_dot = np.empty(n), np.empty(n)
    pw = np.zeros((5, 4))
    out = np.empty(C)
    for q in range(C):
        arena[:] = 0.0
        theta[:] = thetas[q]
        state[:] = 0.0
        ranges[0, :] = np.inf
        ranges[1, :] = -np.inf
        x[:] = x0
        acc = 0.0
        ok = True
        for k in range(n_steps):
            t = t0 + k * h
            sinusoid_into(t, ra, rb, rc, roff, xd, xd_dot)
            lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges)
            drift(x, f)
            f2 = 0.0
            usum = 0.0
            for i in range(n):
                r = f[i] - phi[i]
                f2 += r * r
                usum += u[i]
            acc += f2
            if not np.isfinite(usum):
                ok = False
                break
            advance(t, h, x, u, d_amp, d_freq, integrator, n_sub, pw)
            if not np.isfinite(x.sum()):
                ok = False
                break
        out[q] = h * acc if ok else np.inf
    return out
