"""The compiled loops of the Monte Carlo search (:mod:`cosim.studies.init_search`).

:func:`kan_block_costs`, :func:`dnn_block_costs` and :func:`lstm_block_costs`
advance a block of candidates together through the closed loop of
:func:`cosim.loop.fused.fused_loop` (candidate index innermost,
:mod:`lbkan_fmu.networks.kan_batch`, :mod:`~lbkan_fmu.networks.dnn_batch`,
:mod:`~lbkan_fmu.networks.lstm_batch`), keeping only each candidate's cost
``J`` — each lane's the very number of :func:`serial_costs`, which runs
candidates of any network one after the other through the per-sample
kernels (the reference the tests hold the blocks to).  Both release the GIL so that the
search can spread blocks over threads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cosim.loop.reference import SinusoidParams, sinusoid_into
from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.lyapunov import KernelState, arena_size, arena_views, lb_step, unpack
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM
from lbkan_fmu.networks.dnn_batch import dnn_batch_arrays, dnn_batch_lb_step
from lbkan_fmu.networks.kan_batch import KB_VEC, kan_batch_arrays, kan_batch_lb_step
from lbkan_fmu.networks.kan_batch_norm import V_ERR, V_N2, kan_batch_norm_sync
from lbkan_fmu.networks.lstm_batch import lstm_batch_arrays, lstm_batch_lb_step
from plants.four_state import PlantParams, advance_known, advance_lanes, drift, drift_lanes, scratch

#: Steps between re-sums of the batched ``‖θ̂‖²`` estimates (keeps their error bounds tight).
SYNC_EVERY = 256

#: The decorator of the block loops (entry points called from worker threads: the GIL released).
loop_kernel = njit(cache=True, error_model="numpy", nogil=True)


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


@inline_kernel
def _lanes(x0, C):
    """Per-lane arrays of a block: ``x`` (n, C) every column ``x0``; ``e, u, phi, f`` (n, C);
    ``acc`` (C,) zero; ``alive`` (C,) true."""
    n = x0.shape[0]
    x = np.empty((n, C))
    for i in range(n):
        for c in range(C):
            x[i, c] = x0[i]
    return (x, np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.empty((n, C)), np.zeros(C),
            np.ones(C, dtype=np.bool_))


@inline_kernel
def add_costs(f, phi, u, acc, alive):
    """``acc[c] += ‖f − Φ̂‖²`` (the sum of ``fused_loop``, in its order); a lane with a non-finite ``u`` dies."""
    for c in range(acc.shape[0]):
        f2 = 0.0
        usum = 0.0
        for i in range(f.shape[0]):
            r = f[i, c] - phi[i, c]
            f2 += r * r
            usum += u[i, c]
        acc[c] += f2
        alive[c] = alive[c] and np.isfinite(usum)


@inline_kernel
def park_diverged(x, thT, state, vec, alive):
    """Mark a lane with a non-finite state dead and park every dead lane at zero (``x``, ``θ̂``, ``state``,
    its norm estimate), so that non-finite or huge values cannot slow the block down."""
    for c in range(alive.shape[0]):
        sx = 0.0
        for i in range(x.shape[0]):
            sx += x[i, c]
        if not (alive[c] and np.isfinite(sx)):
            alive[c] = False
            for i in range(x.shape[0]):
                x[i, c] = 0.0
            for r in range(thT.shape[0]):
                thT[r, c] = 0.0
            for r in range(state.shape[0]):
                state[r, c] = 0.0
            vec[V_N2, c] = 0.0
            vec[V_ERR, c] = 0.0


@inline_kernel
def block_result(lanes, h):
    """``J`` (C,) of a block's ``lanes`` (:func:`_lanes`) after its steps: ``h·acc``, ``inf`` for a dead lane."""
    acc, alive = lanes[5], lanes[6]
    out = np.empty(acc.shape[0])
    for c in range(acc.shape[0]):
        out[c] = h * acc[c] if alive[c] else np.inf
    return out


@inline_kernel
def _block_head(k, loop, xd, xd_dot, thT, vec):
    """The part of step ``k`` before the controller: its time ``t0 + k h`` (returned), the reference shared
    by all lanes, and every :data:`SYNC_EVERY` steps the re-sum of the ``‖θ̂‖²`` estimates."""
    t = loop.t0 + k * loop.h
    sinusoid_into(t, loop.ref, xd, xd_dot)
    if k % SYNC_EVERY == 0:
        kan_batch_norm_sync(thT, vec)
    return t


@inline_kernel
def _block_tail(t, loop, x, u, f, phi, thT, state, vec, acc, alive, work, pt):
    """The part of a step after the controller, for every lane: cost, plant, divergence."""
    drift_lanes(x, f, pt)
    add_costs(f, phi, u, acc, alive)
    advance_lanes(t, loop.h, x, u, f, loop.plant, work, pt)
    park_diverged(x, thT, state, vec, alive)


@loop_kernel
def kan_block_costs(thT, loop):
    """``J`` of each candidate of a block (KAN, built-in plant) on ``loop`` (:class:`SearchLoop`);
    ``thT`` (p, C) is advanced in place.

    Why a loop per network (with :func:`dnn_block_costs`, :func:`lstm_block_costs`): each batched
    network step takes its own record of arrays, which the loop must name to compile it.

    :func:`cosim.loop.fused.fused_loop` with the per-candidate arrays widened
    to ``(·, C)`` and the reference computed once for all lanes.

    Returns
    -------
    ndarray, shape (C,)
        ``h Σ_k ‖f(x_k) − Φ̂_k‖²``, ``inf`` where the loop diverged.
    """
    kb, lanes, (xd, xd_dot), state = kan_block_start(thT, loop)
    work, pt = scratch(thT.shape[1])
    _kan_block_steps(thT, loop, kb, lanes, xd, xd_dot, state, work, pt)
    return block_result(lanes, loop.h)


@step_kernel
def _kan_block_steps(thT, loop, kb, lanes, xd, xd_dot, state, work, pt):
    """The steps of :func:`kan_block_costs` on the arrays its shell makes (:func:`_lanes` as ``lanes``).

    Without numba's reference counts (:data:`lbkan_fmu.jit.step_kernel`): each array a step's inlined
    helpers bind would otherwise count a reference, an atomic pair (1.2 % of a 60-s block's time by perf).
    """
    x, e, u, phi, f, acc, alive = lanes
    for k in range(loop.n_steps):
        t = kan_block_control(k, loop, thT, kb, x, xd, xd_dot, e, u, phi)
        _block_tail(t, loop, x, u, f, phi, thT, state, kb[KB_VEC], acc, alive, work, pt)


@inline_kernel
def _block_arrays(loop, C, state_rows):
    """The arrays every block loop makes beside its network's: ``(_lanes, (xd, xd_dot), state)``, the
    reference shared by the lanes (n,) each and the recurrent state ``state`` (state_rows, C), zero."""
    n = loop.x0.shape[0]
    return _lanes(loop.x0, C), (np.empty(n), np.empty(n)), np.zeros((state_rows, C))


@inline_kernel
def kan_block_start(thT, loop):
    """The arrays of a KAN block of ``thT.shape[1]`` lanes: ``(kan_batch_arrays, _lanes, (xd, xd_dot), state)``
    (:func:`kan_block_costs`; also the FMU search's block, :mod:`cosim.loop.fmu_search_lanes`)."""
    C = thT.shape[1]
    lanes, ref, state = _block_arrays(loop, C, 0)
    return kan_batch_arrays(loop.ip, C), lanes, ref, state


@inline_kernel
def kan_block_control(k, loop, thT, kb, x, xd, xd_dot, e, u, phi):
    """Step ``k`` of a KAN block up to the plant: :func:`_block_head` and the batched Lb-KAN step; its time."""
    t = _block_head(k, loop, xd, xd_dot, thT, kb[KB_VEC])
    kan_batch_lb_step(x, xd, xd_dot, thT, loop.ip, loop.fp, loop.gains, loop.h, kb, e, u, phi)
    return t


@loop_kernel
def dnn_block_costs(thT, loop):
    """:func:`kan_block_costs` for a DNN (:mod:`lbkan_fmu.networks.dnn_batch`)."""
    C = thT.shape[1]
    nb = dnn_batch_arrays(loop.ip, C)
    lanes, (xd, xd_dot), state = _block_arrays(loop, C, 0)
    work, pt = scratch(C)
    _dnn_block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)
    return block_result(lanes, loop.h)


@step_kernel
def _dnn_block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt):
    """The steps of :func:`dnn_block_costs`, as :func:`_kan_block_steps`."""
    h, ip, gains = loop.h, loop.ip, loop.gains
    act, pre, dlt, gl, cols, vec = nb
    x, e, u, phi, f, acc, alive = lanes
    for k in range(loop.n_steps):
        t = _block_head(k, loop, xd, xd_dot, thT, vec)
        dnn_batch_lb_step(x, xd, xd_dot, thT, ip, gains, h, act, pre, dlt, gl, cols, vec, e, u, phi)
        _block_tail(t, loop, x, u, f, phi, thT, state, vec, acc, alive, work, pt)


@loop_kernel
def lstm_block_costs(thT, loop):
    """:func:`kan_block_costs` for an LSTM (:mod:`lbkan_fmu.networks.lstm_batch`); ``[ĥ; ĉ]`` per lane from zero."""
    C = thT.shape[1]
    nb = lstm_batch_arrays(loop.ip, C)
    lanes, (xd, xd_dot), state = _block_arrays(loop, C, loop.state_size)
    work, pt = scratch(C)
    _lstm_block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)
    return block_result(lanes, loop.h)


@step_kernel
def _lstm_block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt):
    """The steps of :func:`lstm_block_costs`, as :func:`_kan_block_steps`."""
    h, ip, gains = loop.h, loop.ip, loop.gains
    zt, ha, cn, z, kq, dh, gl, cols, vec = nb
    x, e, u, phi, f, acc, alive = lanes
    for k in range(loop.n_steps):
        t = _block_head(k, loop, xd, xd_dot, thT, vec)
        lstm_batch_lb_step(x, xd, xd_dot, thT, state, ip, gains, h, zt, ha, cn, z, kq, dh, gl, cols, vec, e, u, phi)
        _block_tail(t, loop, x, u, f, phi, thT, state, vec, acc, alive, work, pt)


#: The block loop of each network kind (:func:`cosim.studies.init_search.evaluate`).
BLOCK_COSTS = {KIND_KAN: kan_block_costs, KIND_DNN: dnn_block_costs, KIND_LSTM: lstm_block_costs}


@loop_kernel
def serial_costs(thetas, loop):
    """``J`` of each row of ``thetas`` (C, p) on ``loop`` (:class:`SearchLoop`), one candidate after
    the other, for any network kind.

    Why a loop of its own: it is the blocks' reference, the per-sample kernels of the fused loop
    run one candidate at a time, which the tests hold every lane of a block to.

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
