"""The Monte Carlo search's block loop on an FMU plant: ``C`` candidates, ``C`` instances of one FMU.

:func:`kan_fmu_block_costs` is :func:`cosim.loop.search_lanes.block_costs`
with the plant replaced by co-simulation FMU instances, one per lane: the
same reference, the same batched Lb-KAN step
(:func:`lbkan_fmu.networks.kan_batch.kan_batch_lb_step`, each lane bit for
bit :func:`lbkan_fmu.lyapunov.lb_step`), the same cost sums and divergence
handling (the pieces of :mod:`cosim.loop.search_lanes`), and per live lane
the calls of :func:`cosim.loop.fmu_loop.fmu_loop` in its order — the drift
read after the controller, then ``set u``/``doStep``/``get x`` — through the
C addresses of that lane's instance (:func:`plants.fmu.step_kernels.cs_step`).
So each lane's ``J`` is the number the single-candidate FMU loop gives
(:func:`cosim.studies.fmu_search.candidate_cost`).

A lane stops (``J = inf``, parked as a diverged lane) where the single loop
would end the candidate: a status worse than Warning from any call (its
status, call and time left in that lane's ``irep``/``frep`` for the caller's
status policy), a non-finite ``u`` or a non-finite state.  Warnings are noted
per lane in ``warn`` (the first ``W``; ``irep[c, R_NWARN]`` counts them all).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cosim.loop.search_lanes import add_costs, block_head, block_result, block_start, loop_kernel, park_diverged
from cosim.loop.reference import SinusoidParams
from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.networks.kan_batch import kan_batch_arrays, kan_batch_lb_step
from plants.fmu.compiled import FMUKernelPlan
from plants.fmu.step_kernels import cs_step, measured_state, read_drift_at


class FMUSearchLoop(NamedTuple):
    """The FMU search scenario as :func:`kan_fmu_block_costs` takes it.

    ``x0`` (n,) the state the reset FMU reports (after the state map), ``t0``,
    ``h``, ``n_steps``, ``ref`` (:class:`cosim.loop.reference.SinusoidParams`);
    the network's ``ip``, ``fp``, ``gains`` (4,).
    """

    x0: np.ndarray
    t0: float
    h: float
    n_steps: int
    ref: SinusoidParams
    ip: np.ndarray
    fp: np.ndarray
    gains: np.ndarray


class FMULanes(NamedTuple):
    """``C`` running instances of one co-simulation FMU, one per lane.

    ``plan`` the first instance's :class:`plants.fmu.compiled.FMUKernelPlan`:
    the value references, the state map, the buffers and out-arguments every
    lane uses in turn (scratch: a lane's values are copied out before the next
    lane's call). Per lane ``c``: ``comps[c]`` the component, ``fns[c]`` (7,) the
    C addresses of its binary, ``lasts[c]`` the address of its FMI 3.0
    ``lastSuccessfulTime``; ``warn`` (C, W, 2), ``irep`` (C, 8) int64, ``frep``
    (C, 4) its reports (:mod:`plants.fmu.step_kernels`), zeroed by the caller.
    ``y``, ``fc`` (n,), ``uc`` (n_u,) scratch.
    """

    plan: FMUKernelPlan
    comps: np.ndarray
    fns: np.ndarray
    lasts: np.ndarray
    warn: np.ndarray
    irep: np.ndarray
    frep: np.ndarray
    y: np.ndarray
    fc: np.ndarray
    uc: np.ndarray


@inline_kernel
def _lane_drift(f, alive, lanes):
    """``f[:, c]`` (mapped) read from lane ``c``'s FMU, every live lane; a lane whose read fails dies."""
    p, fc = lanes.plan, lanes.fc
    for c in range(f.shape[1]):
        if alive[c]:
            if read_drift_at(p, lanes.comps[c], lanes.fns[c], fc, lanes.warn[c], lanes.irep[c], lanes.frep[c]):
                alive[c] = False
                continue
            for i in range(f.shape[0]):
                f[i, c] = fc[i]


@inline_kernel
def _lane_steps(t, h, x, u, alive, lanes):
    """Each live lane's FMU from ``t`` to ``t + h`` with ``u[:, c]`` held, ``x[:, c]`` its mapped states (as
    :func:`cosim.loop.fmu_loop.fmu_loop`); a lane whose call fails or whose state is not finite dies."""
    p, y, uc = lanes.plan, lanes.y, lanes.uc
    for c in range(x.shape[1]):
        if not alive[c]:
            continue
        for i in range(uc.shape[0]):
            uc[i] = u[i, c]
        if cs_step(p, lanes.comps[c], lanes.fns[c], lanes.lasts[c], t, h, uc, y, lanes.warn[c], lanes.irep[c],
                   lanes.frep[c]):
            alive[c] = False
            continue
        measured_state(p, y, x[:, c])
        for i in range(x.shape[0]):
            if not abs(x[i, c]) < np.inf:        # NaN too: fmu_loop's BAD_STATE with no state limit
                alive[c] = False


@inline_kernel
def _fmu_tail(t, h, x, u, f, phi, thT, state, vec, acc, alive, lanes):
    """:func:`cosim.loop.search_lanes.block_stepper`'s step after the controller with the FMU lanes as the plant."""
    _lane_drift(f, alive, lanes)
    add_costs(f, phi, u, acc, alive)
    _lane_steps(t, h, x, u, alive, lanes)
    park_diverged(x, thT, state, vec, alive)


@loop_kernel
def kan_fmu_block_costs(thT, loop, lanes):
    """``J`` of each candidate of a block (KAN) on FMU lanes; ``thT`` (p, C) is advanced in place.

    Why a loop of its own: each lane is an FMU instance stepped by its own C calls, and a lane
    whose call fails dies alone, where the built-in plant's block steps every lane at once.

    Parameters
    ----------
    thT : ndarray, shape (p, C)
    loop : FMUSearchLoop
    lanes : FMULanes
        ``C`` instances just reset (module docstring).

    Returns
    -------
    ndarray, shape (C,)
        ``h Σ_k ‖f(x_k) − Φ̂_k‖²``, ``inf`` where the candidate stopped.
    """
    block_lanes, (xd, xd_dot), state = block_start(loop, thT.shape[1], 0)
    kb = kan_batch_arrays(loop.ip, thT.shape[1])
    _kan_fmu_block_steps(thT, loop, lanes, kb, block_lanes, xd, xd_dot, state)
    return block_result(block_lanes, loop.h)


@step_kernel
def _kan_fmu_block_steps(thT, loop, lanes, kb, block_lanes, xd, xd_dot, state):
    """The steps of :func:`kan_fmu_block_costs`, without reference counts, as
    :func:`cosim.loop.search_lanes.block_costs`' steps."""
    x, e, u, phi, f, acc, alive = block_lanes
    for k in range(loop.n_steps):
        t = block_head(k, loop, xd, xd_dot, thT, kb.vec)
        # The KAN's batched step by name, not through search_lanes.batch_lb_step: inlined here, with this
        # loop's record (FMUSearchLoop), that overload gave costs far from the built-in plant's
        # (tests/test_fmu_search.py; the cause not yet found), and this block is KAN only.
        kan_batch_lb_step(x, xd, xd_dot, thT, loop.ip, loop.fp, loop.gains, loop.h, kb, e, u, phi)
        _fmu_tail(t, loop.h, x, u, f, phi, thT, state, kb.vec, acc, alive, lanes)
