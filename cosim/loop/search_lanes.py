"""The compiled loops of the Monte Carlo search (:mod:`cosim.studies.init_search`).

:func:`block_costs` advances a block of candidates of any network together through the closed loop of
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
from numba.extending import overload

from cosim.loop.reference import SinusoidParams
from cosim.loop.signals import sinusoid_into
from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.lyapunov import KernelState, arena_size, arena_views, lb_step, unpack
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM
from lbkan_fmu.networks.dnn_batch import (DnnBlock, DnnBlockScreen, dnn_batch_arrays, dnn_batch_lb_step,
                                          dnn_batch_lb_step_screen)
from lbkan_fmu.networks.kan_batch import (KanBlock, KanBlockScreen, kan_batch_arrays, kan_batch_lb_step,
                                          kan_batch_lb_step_screen)
from lbkan_fmu.networks.kan_batch_norm import V_ERR, V_N2, kan_batch_norm_sync
from lbkan_fmu.networks.lstm_batch import (LstmBlock, LstmBlockScreen, lstm_batch_arrays, lstm_batch_lb_step,
                                           lstm_batch_lb_step_screen)
from plants.four_state import PlantParams, advance_known, advance_lanes, drift, drift_lanes, scratch

#: Steps between re-sums of the batched ``‖θ̂‖²`` estimates (keeps their error bounds tight).
SYNC_EVERY = 256

#: The decorator of the block loops (entry points called from worker threads: the GIL released).
loop_kernel = njit(cache=True, error_model="numpy", nogil=True, fastmath=False)       # (lbkan_fmu.jit.kernel: why set)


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
def block_head(k, loop, xd, xd_dot, thT, vec):
    """The part of step ``k`` before the controller: its time ``t0 + k h`` (returned), the reference shared
    by all lanes, and every :data:`SYNC_EVERY` steps the re-sum of the ``‖θ̂‖²`` estimates."""
    t = loop.t0 + k * loop.h
    sinusoid_into(t, loop.ref, xd, xd_dot)
    if k % SYNC_EVERY == 0:
        kan_batch_norm_sync(thT, vec)
    return t


def batch_lb_step(nb, x, xd, xd_dot, thT, state, loop, e, u, phi):
    """The batched Lyapunov-based step of the network whose block arrays ``nb`` are, every lane.

    Compiled code only: numba picks the network's kernel by the type of the
    record ``nb`` (:class:`~lbkan_fmu.networks.kan_batch.KanBlock`,
    :class:`~lbkan_fmu.networks.dnn_batch.DnnBlock`,
    :class:`~lbkan_fmu.networks.lstm_batch.LstmBlock`) as it compiles the
    caller, and inlines the choice, so one block loop serves the three.
    ``loop`` gives ``ip``, ``fp``, ``gains`` and ``h``; ``state`` (rows, C) is
    the LSTM's ``[ĥ; ĉ]`` (no rows for the others).
    """
    raise TypeError("batch_lb_step is called from compiled code only")


@overload(batch_lb_step, inline="always", jit_options={"error_model": "numpy"})
def _batch_lb_step_of(nb, x, xd, xd_dot, thT, state, loop, e, u, phi):
    # The screening records (``*BlockScreen``, :data:`SCREEN_BLOCK_ARRAYS`) pick the networks'
    # kernels over vectorised math (:mod:`cosim.loop.screen_lanes`), the others the exact ones.
    record = getattr(nb, "instance_class", None)
    if record in (KanBlock, KanBlockScreen):
        kan_step = kan_batch_lb_step if record is KanBlock else kan_batch_lb_step_screen

        def kan(nb, x, xd, xd_dot, thT, state, loop, e, u, phi):
            kan_step(x, xd, xd_dot, thT, loop.ip, loop.fp, loop.gains, loop.h, nb, e, u, phi)
        return kan
    if record in (DnnBlock, DnnBlockScreen):
        dnn_step = dnn_batch_lb_step if record is DnnBlock else dnn_batch_lb_step_screen

        def dnn(nb, x, xd, xd_dot, thT, state, loop, e, u, phi):
            dnn_step(x, xd, xd_dot, thT, loop.ip, loop.gains, loop.h, nb, e, u, phi)
        return dnn
    if record in (LstmBlock, LstmBlockScreen):
        lstm_step = lstm_batch_lb_step if record is LstmBlock else lstm_batch_lb_step_screen

        def lstm(nb, x, xd, xd_dot, thT, state, loop, e, u, phi):
            lstm_step(x, xd, xd_dot, thT, state, loop.ip, loop.gains, loop.h, nb, e, u, phi)
        return lstm
    return None


@loop_kernel
def block_costs(thT, loop, nb):
    """``J`` of each candidate of a block (built-in plant) on ``loop`` (:class:`SearchLoop`); ``thT`` (p, C)
    is advanced in place; ``nb`` the network's block arrays (:data:`BLOCK_ARRAYS`).

    Why a loop of its own: the built-in plant steps every lane at once, beside the FMU lanes'
    per-instance C calls and the serial reference; numba compiles it once per network record.

    :func:`cosim.loop.fused.fused_loop` with the per-candidate arrays widened
    to ``(·, C)`` and the reference computed once for all lanes.

    Returns
    -------
    ndarray, shape (C,)
        ``h Σ_k ‖f(x_k) − Φ̂_k‖²``, ``inf`` where the loop diverged.
    """
    lanes, (xd, xd_dot), state = block_start(loop, thT.shape[1], loop.state_size)
    work, pt = scratch(thT.shape[1])
    _block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)
    return block_result(lanes, loop.h)


def block_stepper(drift_of, advance_of):
    """``steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)``: the steps of a block loop over the
    lanes' drift ``drift_of(x, f, pt)`` and integrator ``advance_of(t, h, x, u, f, pp, work, pt)``
    (the signatures of :func:`plants.four_state.drift_lanes`, :func:`~plants.four_state.advance_lanes`).

    Each step: :func:`block_control` (reference, norm re-sum, the network's batched step), then
    for every lane the cost, the plant and the divergence test.  The exact loop's are the plant's
    own functions; the screening loop's (:mod:`cosim.loop.screen_lanes`) the drift in vectorised
    math.  Both are free variables, inlined where they are called.
    """

    @inline_kernel
    def steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt):
        x, e, u, phi, f, acc, alive = lanes
        for k in range(loop.n_steps):
            t = block_control(k, loop, thT, nb, state, x, xd, xd_dot, e, u, phi)
            drift_of(x, f, pt)
            add_costs(f, phi, u, acc, alive)
            advance_of(t, loop.h, x, u, f, loop.plant, work, pt)
            park_diverged(x, thT, state, nb.vec, alive)

    return steps


_exact_steps = block_stepper(drift_lanes, advance_lanes)


@step_kernel
def _block_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt):
    """The steps of :func:`block_costs` on the arrays its shell makes (:func:`_lanes` as ``lanes``).

    Without numba's reference counts (:data:`lbkan_fmu.jit.step_kernel`): each array a step's inlined
    helpers bind would otherwise count a reference, an atomic pair (1.2 % of a 60-s block's time by perf).
    A module-level function over :func:`block_stepper`'s: numba's disk cache keys a closure by its
    free variables' pickles, which differ from process to process.
    """
    _exact_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)


@inline_kernel
def block_start(loop, C, state_rows):
    """The arrays every block loop makes beside its network's: ``(_lanes, (xd, xd_dot), state)``, the
    reference shared by the lanes (n,) each and the recurrent state ``state`` (state_rows, C), zero
    (:func:`block_costs`; also the FMU search's block, :mod:`cosim.loop.fmu_search_lanes`)."""
    n = loop.x0.shape[0]
    return _lanes(loop.x0, C), (np.empty(n), np.empty(n)), np.zeros((state_rows, C))


@inline_kernel
def block_control(k, loop, thT, nb, state, x, xd, xd_dot, e, u, phi):
    """Step ``k`` of a block up to the plant: :func:`block_head` and the network's batched step; its time."""
    t = block_head(k, loop, xd, xd_dot, thT, nb.vec)
    batch_lb_step(nb, x, xd, xd_dot, thT, state, loop, e, u, phi)
    return t


#: The block arrays of each network kind, ``arrays(ip, C)``, the record :func:`block_costs` takes.
BLOCK_ARRAYS = {KIND_KAN: kan_batch_arrays, KIND_DNN: dnn_batch_arrays, KIND_LSTM: lstm_batch_arrays}
#: The screening records of each kind (:func:`batch_lb_step` steps them over vectorised math).
SCREEN_RECORDS = {KIND_KAN: KanBlockScreen, KIND_DNN: DnnBlockScreen, KIND_LSTM: LstmBlockScreen}


def screen_block_arrays(kind, ip, C):
    """:data:`BLOCK_ARRAYS` of network ``kind`` as its screening record (:data:`SCREEN_RECORDS`)."""
    return SCREEN_RECORDS[kind](*BLOCK_ARRAYS[kind](ip, C))


def costs_of_block(thT, loop):
    """``J`` (C,) of the candidates ``thT`` (p, C) on ``loop``: :func:`block_costs` with the arrays of
    ``loop.kind``'s network (made here; releases the GIL while the block runs)."""
    return block_costs(thT, loop, BLOCK_ARRAYS[loop.kind](loop.ip, thT.shape[1]))


#: The block loop of each network kind (:func:`cosim.studies.init_search.evaluate`): all :func:`costs_of_block`.
BLOCK_COSTS = {KIND_KAN: costs_of_block, KIND_DNN: costs_of_block, KIND_LSTM: costs_of_block}
#: The KAN's (the name the benchmarks use).
kan_block_costs = costs_of_block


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
