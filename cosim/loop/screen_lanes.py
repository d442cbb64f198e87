"""The search's *screening* block loop: the exact block loop with the plant's drift in vectorised math.

:func:`cosim.loop.search_lanes.block_costs` evaluates the four-state plant's
drift (:func:`plants.four_state.drift`) one lane at a time, seven glibc calls
per evaluation, four evaluations per candidate-step (the cost's and RK4's
three later stages) — kept so for each lane to give the reference loop's
number, and so do the networks' activations (SiLU's ``exp``, 14 a candidate-step in
the paper's KAN; the Lb-DNN's ``tanh``; the Lb-LSTM's ``tanh`` and sigmoid ``exp``).
:func:`screen_block_costs` is the same loop (the same reference, cost,
divergence test, integrator and network kernels, in the same order) with the
drift computed for all lanes at once by :mod:`lbkan_fmu.screen_math`'s
polynomials, a loop LLVM vectorises, and the network's kernels the instances
over those polynomials (its screening record,
:func:`cosim.loop.search_lanes.screen_block_arrays`: ``*_batch_lb_step_screen``).  Its
``J`` is a *screening* cost: within a relative ``δ`` of the exact one
(:data:`cosim.studies.screening.DELTA`), not equal to it; the search
re-scores its best candidates with the exact loop.

The integrator is the plant's own, :func:`plants.four_state.lanes_stepper` over the screening
drift (a free variable numba inlines), so the slope ``k = (f + u) + d(t)`` and the RK4 stages are
the plant's operations in the plant's order.
"""

from __future__ import annotations

import numpy as np

from cosim.loop.search_lanes import block_result, block_start, block_stepper, loop_kernel, screen_block_arrays
from lbkan_fmu import screen_math as sm
from lbkan_fmu.jit import inline_kernel, step_kernel
from plants.four_state import lanes_stepper, scratch


@inline_kernel
def screen_drift_flat(x, f, C):
    """``f = f(x)`` of the paper plant for every lane, ``x``, ``f`` flat views of (4, C) arrays
    (element ``i·C + c``): :func:`plants.four_state.drift`'s formulas with :mod:`lbkan_fmu.screen_math`'s
    functions, one loop over the lanes (SIMD)."""
    pi = np.pi
    for c in range(C):
        x0, x1, x2, x3 = x[c], x[C + c], x[2 * C + c], x[3 * C + c]
        f[c] = 4.0 * sm.tanh(x0 + sm.sin(pi * x1))
        f[C + c] = 5.0 * sm.exp(-(x1 * x1 + x2 * x2)) - 2.0
        f[2 * C + c] = 3.0 * sm.sin(pi * (x0 + x3)) + 2.0 * sm.cos(pi * (x2 + x1))
        f[3 * C + c] = 4.0 / (1.0 + sm.exp(-(x0 - x1))) + sm.sin(2.0 * x3) - 2.0


@inline_kernel
def screen_drift_lanes(x, f, pt):
    """``f[:, c] ≈ f(x[:, c])`` for every lane (``x``, ``f`` C-contiguous (4, C)), :func:`screen_drift_flat`
    (``pt`` unused: the signature of :func:`plants.four_state.drift_lanes`)."""
    screen_drift_flat(x.reshape(-1), f.reshape(-1), x.shape[1])


@inline_kernel
def _screen_drift_pt(x, f, C, pt):
    """:func:`screen_drift_flat` in the lane drift's signature of :func:`plants.four_state.lanes_stepper`."""
    screen_drift_flat(x, f, C)


#: :func:`plants.four_state.advance_lanes`' integrator on flat views, over the screening drift.
_advance_flat = lanes_stepper(_screen_drift_pt)


@inline_kernel
def screen_advance_lanes(t, h, x, u, f, pp, work, pt):
    """:func:`plants.four_state.advance_lanes` (``x``, ``u``, ``f`` C-contiguous (4, C)) over the screening drift."""
    _advance_flat(t, h, x.reshape(-1), u.reshape(-1), f.reshape(-1), x.shape[1], pp, work, pt)


_screen_steps_of = block_stepper(screen_drift_lanes, screen_advance_lanes)


@step_kernel
def _screen_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt):
    """The steps of :func:`screen_block_costs`: :func:`cosim.loop.search_lanes.block_stepper` over the
    screening drift (no reference counts, as the exact block's)."""
    _screen_steps_of(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)


@loop_kernel
def screen_block_costs(thT, loop, nb):
    """Screening ``J`` (C,) of a block: :func:`cosim.loop.search_lanes.block_costs` with the drift in
    vectorised math (module docstring); ``nb`` a screening record (its network's activations in
    vectorised math too); ``thT`` (p, C) advanced in place; ``inf`` where it diverged."""
    lanes, (xd, xd_dot), state = block_start(loop, thT.shape[1], loop.state_size)
    work, pt = scratch(thT.shape[1])
    _screen_steps(thT, loop, nb, lanes, xd, xd_dot, state, work, pt)
    return block_result(lanes, loop.h)


def screen_costs_of_block(thT, loop):
    """Screening ``J`` (C,) of the candidates ``thT`` (p, C) on ``loop`` (:class:`~cosim.loop.search_lanes.SearchLoop`),
    the network's screening record made here (the GIL released while the block runs)."""
    return screen_block_costs(thT, loop, screen_block_arrays(loop.kind, loop.ip, thT.shape[1]))
