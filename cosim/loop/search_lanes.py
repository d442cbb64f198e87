"""The compiled loops of the Monte Carlo search (:mod:`cosim.studies.init_search`).

:func:`kan_block_costs` advances a block of KAN candidates together through
the closed loop of :func:`cosim.loop.fused.fused_loop` (candidate index
innermost, :mod:`lbkan_fmu.networks.kan_batch`), keeping only each candidate's cost
``J``; :func:`serial_costs` runs candidates of any network one after the
other through the per-sample kernels.  Both release the GIL so that the
search can spread blocks over threads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cosim.loop.reference import SinusoidParams, sinusoid_into
from lbkan_fmu.lyapunov import KernelState, arena_size, arena_views, lb_step, unpack
from lbkan_fmu.networks.kan_batch import kan_batch_arrays, kan_batch_lb_step
from lbkan_fmu.networks.kan_batch_norm import V_ERR, V_N2, kan_batch_norm_sync
from plants.four_state import PlantParams, advance_known, advance_lanes, drift, drift_lanes, scratch

#: Steps between re-sums of the batched ``‖θ̂‖²`` estimates (keeps their error bounds tight).
SYNC_EVERY = 256

# Entry points called from worker threads: released GIL.
_loop_kernel = njit(cache=True, error_model="numpy", nogil=True)


class SearchLoop(NamedTuple):
    """The search scenario as the compiled loops take it.

    ``x0`` (n,), ``t0``, ``h``, ``n_steps``; ``ref``
    (:class:`cosim.loop.reference.SinusoidParams`), ``plant``
    (:class:`plants.four_state.PlantParams`); the network: ``kind``, ``ip``,
    ``fp``, ``gains`` (4,), ``state_size``, ``work_size``, ``n_nodes``.
    """

    x0: np.ndarray
    t0: float
    h: float
    n_steps: int
    ref: SinusoidParams
    plant: PlantParams
    kind: int
    ip: np.ndarray
    fp: np.ndarray
    gains: np.ndarray
    state_size: int
    work_size: int
    n_nodes: int


@_loop_kernel
def kan_block_costs(thT, loop):
    """``J`` of each candidate of a block (KAN, built-in plant) on ``loop`` (:class:`SearchLoop`);
    ``thT`` (p, C) is advanced in place.

    :func:`cosim.loop.fused.fused_loop` with the per-candidate arrays widened
    to ``(·, C)`` and the reference computed once for all lanes.

    Returns
    -------
    ndarray, shape (C,)
        ``h Σ_k ‖f(x_k) − Φ̂_k‖²``, ``inf`` where the loop diverged.
    """
    x0, h, ip, fp, gains = loop.x0, loop.h, loop.ip, loop.fp, loop.gains
    n, C = x0.shape[0], thT.shape[1]
    act, dlt, X, dX, span, tmp, cols, vec = kan_batch_arrays(ip, C)
    x = np.empty((n, C))
    for i in range(n):
        for c in range(C):
            x[i, c] = x0[i]
    e, u, phi, f = np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.empty((n, C))
    work, pt = scratch(C)
    xd, xd_dot = np.empty(n), np.empty(n)
    acc = np.zeros(C)
    alive = np.ones(C, dtype=np.bool_)
    for k in range(loop.n_steps):
        t = loop.t0 + k * h
        sinusoid_into(t, loop.ref, xd, xd_dot)
        if k % SYNC_EVERY == 0:
            kan_batch_norm_sync(thT, vec)
        kan_batch_lb_step(x, xd, xd_dot, thT, ip, fp, gains, h, act, dlt, X, dX, span, tmp, cols, vec, e, u, phi)
        drift_lanes(x, f, pt)
        for c in range(C):
            f2 = 0.0
            usum = 0.0
            for i in range(n):
                r = f[i, c] - phi[i, c]
                f2 += r * r
                usum += u[i, c]
            acc[c] += f2
            alive[c] = alive[c] and np.isfinite(usum)
        advance_lanes(t, h, x, u, f, loop.plant, work, pt)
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
def serial_costs(thetas, loop):
    """``J`` of each row of ``thetas`` (C, p) on ``loop`` (:class:`SearchLoop`), one candidate after
    the other, for any network kind.

    The loop of :func:`cosim.loop.fused.fused_loop` (same kernels, same order)
    keeping only the cost.  Returns shape (C,), ``inf`` where it diverged.
    """
    C, p = thetas.shape
    x0, h = loop.x0, loop.h
    n = x0.shape[0]
    arena = np.zeros(arena_size(p, loop.work_size))     # θ̂, g, work laid out as LyapunovController does
    theta, g, work = arena_views(arena, p)
    ctrl = KernelState(loop.kind, theta, np.zeros(loop.state_size), loop.ip, loop.fp, work, g, loop.gains,
                       np.empty(n), np.empty((2, loop.n_nodes)))
    x, e, u, f = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    xd, xd_dot = np.empty(n), np.empty(n)
    pw, pt = scratch(1)
    kind, _, state, ip, fp, _, _, gains, ranges = unpack(ctrl)        # once: see fused_loop
    out = np.empty(C)
    for q in range(C):
        arena[:] = 0.0
        theta[:] = thetas[q]
        ctrl.state[:] = 0.0
        ctrl.ranges[0, :] = np.inf
        ctrl.ranges[1, :] = -np.inf
        x[:] = x0
        acc = 0.0
        ok = True
        for k in range(loop.n_steps):
            t = loop.t0 + k * h
            sinusoid_into(t, loop.ref, xd, xd_dot)
            lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, ctrl.phi, ranges)
            drift(x, f)
            f2 = 0.0
            usum = 0.0
            for i in range(n):
                r = f[i] - ctrl.phi[i]
                f2 += r * r
                usum += u[i]
            acc += f2
            if not np.isfinite(usum):
                ok = False
                break
            advance_known(t, h, x, u, f, loop.plant, pw, pt)
            if not np.isfinite(x.sum()):
                ok = False
                break
        out[q] = h * acc if ok else np.inf
    return out
