"""One control step of any Lyapunov-based network controller, compiled.

``lb_step`` is the whole per-sample algorithm of docs/method.md §3 for every network
kind: evaluate ``Φ̂``, apply the control law, back-propagate ``e`` and take
the projected Euler step of ``θ̂``.  Only the network kernels differ between
kinds, selected by an integer so that a single compiled loop (the fused fast
path, the Monte Carlo batch) can drive any of them.

Kernel ABI shared by every network kind: ``ip`` (int64) and ``fp``
(float64) describe the architecture, ``work`` is scratch the forward pass
fills for the backward pass, ``state`` holds recurrent state carried between
steps (empty for feed-forward networks), ``g`` is scratch for a dense
``Φ̂'ᵀ e``.  ``gains = [k_e, k_s, γ, θ̄]``.

The update is written as ``θ̂ ← (1 − hγc) θ̂ + hγ Φ̂'ᵀe`` (the projected Euler
step, :func:`lbkan_fmu.law.projected_euler_update`, with the projection
coefficient ``c``), then the rescale onto the ball.  It needs ``Φ̂'ᵀe`` only
through ``θ̂ᵀΦ̂'ᵀe`` and the add, so the KAN never forms the dense vector:
only the SiLU and ``k + 1`` B-spline entries of each node are non-zero.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.actuation import MAP_FULL
from lbkan_fmu.actuation_kernels import actuate
from lbkan_fmu.networks.dnn_kernels import dnn_forward, dnn_vjp
from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.networks.kan_backprop import kan_add_vjp, kan_backward, kan_backward_add
from lbkan_fmu.networks.kan_kernels import kan_forward, kan_track_ranges
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM
from lbkan_fmu.law import GAMMA, K_E, K_S, THETA_BAR, control_law, dot, projection_coefficient, rescale_to_ball, scale
from lbkan_fmu.networks.lstm_kernels import lstm_commit, lstm_forward, lstm_vjp

#: Gap (floats) between the blocks of an arena, :func:`arena_views`.
ARENA_PAD = 8


class KernelState(NamedTuple):
    """The arrays one controller's compiled step drives (module docstring), as a compiled loop takes them.

    ``kind`` (int), ``theta`` (p,), ``state``, ``ip``, ``fp``, ``work``,
    ``g`` (p,), ``gains`` (4,), ``phi`` (n,) and ``ranges`` (2, n_nodes).
    """

    kind: int
    theta: np.ndarray
    state: np.ndarray
    ip: np.ndarray
    fp: np.ndarray
    work: np.ndarray
    g: np.ndarray
    gains: np.ndarray
    phi: np.ndarray
    ranges: np.ndarray


@inline_kernel
def arena_size(p, w):
    """Length of the block that holds ``θ̂`` (p,), ``g`` (p,) and ``work`` (w,), :func:`arena_views`."""
    return 2 * p + w + 2 * ARENA_PAD


@inline_kernel
def arena_views(arena, p):
    """``(theta, g, work)``: the views of ``arena`` (:func:`arena_size`) in their fixed layout.

    Separately allocated arrays land at random relative offsets, and when
    ``θ̂`` and ``g`` happen to be 4 KiB apart the step runs ~30 % slower
    (store/load aliasing), so timings would depend on the allocator; one
    block with gaps fixes the offsets.  Callable from Python and from kernels.
    """
    return arena[:p], arena[p + ARENA_PAD:2 * p + ARENA_PAD], arena[2 * p + 2 * ARENA_PAD:]


@inline_kernel
def net_forward(kind, x, theta, state, ip, fp, work, phi):
    """``phi = Φ̂(x, θ)`` for the network ``kind``; fills ``work``."""
    if kind == KIND_KAN:
        kan_forward(x, theta, ip, fp, work, phi)
    elif kind == KIND_DNN:
        dnn_forward(x, theta, ip, fp, work, phi)
    elif kind == KIND_LSTM:
        lstm_forward(x, theta, state, ip, fp, work, phi)
    else:
        raise ValueError("unknown network kind")


@inline_kernel
def net_backward(kind, e, theta, state, ip, fp, work, g):
    """Back-propagate ``e`` at the point of the last :func:`net_forward`; return ``θᵀ Φ̂'ᵀ e``.

    The KAN keeps its deltas in ``work``; the others fill ``g = Φ̂'ᵀ e``.  An
    unknown ``kind`` has been refused by that :func:`net_forward`.
    """
    if kind == KIND_KAN:
        return kan_backward(e, theta, ip, fp, work)
    if kind == KIND_DNN:
        dnn_vjp(e, theta, ip, fp, work, g)
    elif kind == KIND_LSTM:
        lstm_vjp(e, theta, state, ip, fp, work, g)
    return dot(theta, g)


@inline_kernel
def net_add_update(kind, alpha, theta, ip, fp, work, g):
    """``θ += α Φ̂'ᵀ e`` after :func:`net_backward` (sparse for the KAN)."""
    if kind == KIND_KAN:
        kan_add_vjp(alpha, theta, ip, fp, work)
    else:
        for i in range(theta.shape[0]):
            theta[i] += alpha * g[i]


@inline_kernel
def net_track_ranges(kind, ip, work, ranges):
    """Widen the running input ranges of the network's nodes (KAN only; others keep none)."""
    if kind == KIND_KAN:
        kan_track_ranges(ip, work, ranges)


@inline_kernel
def net_commit(kind, state, work):
    """Carry recurrent state to the next step (no-op for feed-forward kinds)."""
    if kind == KIND_LSTM:
        lstm_commit(state, work)


@step_kernel
def lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges):
    """One sample of the adaptive controller; updates ``theta`` and ``state`` in place.

    Parameters
    ----------
    kind : int
    x, xd, xd_dot : ndarray, shape (n,)
        Measured state, desired state and its derivative at ``t_k``.
    theta : ndarray, shape (p,)
        ``θ̂_k`` on entry, ``θ̂_{k+1}`` on return.
    state, ip, fp, work : ndarray
        Network kernel arrays (module docstring).
    g : ndarray, shape (p,)
        Scratch for a dense ``Φ̂'ᵀ e``.
    e : ndarray, shape (n,)
        Output: the tracking error ``x − xd``.
    gains : ndarray, shape (4,)
    h : float
        Control step.
    u, phi : ndarray, shape (n,)
        Outputs: the control input and ``Φ̂(x_k, θ̂_k)``.
    ranges : ndarray, shape (2, n_nodes)
        Running minima and maxima of the node inputs, widened in place
        (``n_nodes = 0`` for networks that keep none).

    Returns
    -------
    float
        ``‖θ̂_{k+1}‖``.
    """
    lb_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, u, phi, ranges)
    return lb_update(kind, e, theta, state, ip, fp, work, g, gains, h)


@inline_kernel
def lb_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, u, phi, ranges):
    """The first half of :func:`lb_step`: ``Φ̂``, the node ranges, ``e`` and the law's ``u`` (``v``)."""
    net_forward(kind, x, theta, state, ip, fp, work, phi)
    net_track_ranges(kind, ip, work, ranges)
    for i in range(x.shape[0]):
        e[i] = x[i] - xd[i]
    control_law(phi, e, xd_dot, gains[K_E], gains[K_S], u)


@inline_kernel
def lb_update(kind, e, theta, state, ip, fp, work, g, gains, h):
    """The second half of :func:`lb_step`: the projected Euler step of ``θ̂`` along ``Φ̂'ᵀe``; ``‖θ̂‖``."""
    theta_bar = gains[THETA_BAR]
    hg = h * gains[GAMMA]
    n2 = dot(theta, theta)
    if kind == KIND_KAN and n2 < theta_bar * theta_bar:
        # Inside the ball the projection is off whatever θ̂ᵀΦ̂'ᵀe: one pass does the back-propagation and the add.
        kan_backward_add(e, hg, theta, ip, fp, work)
        return rescale_to_ball(theta, theta_bar)
    tg = net_backward(kind, e, theta, state, ip, fp, work, g)
    c = projection_coefficient(n2, tg, theta_bar)
    if c != 0.0:
        scale(theta, 1.0 - hg * c)
    net_add_update(kind, hg, theta, ip, fp, work, g)
    net_commit(kind, state, work)
    return rescale_to_ball(theta, theta_bar)


@step_kernel
def lb_step_actuated(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, ranges, act, u,
                     clipped, counts):
    """:func:`lb_step` with the input map and limits of :mod:`lbkan_fmu.actuation` inside the step.

    The law gives ``v``; :func:`lbkan_fmu.actuation.actuate` maps and clips
    it into ``u`` and marks the clipped channels; under ``freeze`` the update
    of this same step then leaves them out: ``e_i = 0`` in ``Φ̂'ᵀe`` for each
    clipped channel ``i`` of a diagonal map, no update at all (recurrent
    state still carried) while any channel of a full ``B`` is clipped.
    ``e`` holds the error the update used on return.

    Parameters
    ----------
    kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, phi, ranges
        As for :func:`lb_step`.
    v : ndarray, shape (n,)
        Output: the law's ``v``.
    act : lbkan_fmu.actuation.ActuationParams
    u : ndarray, shape (n,)
        Output: the input to apply.
    clipped, counts
        As for :func:`lbkan_fmu.actuation.actuate`.

    Returns
    -------
    float
        ``‖θ̂_{k+1}‖``.
    """
    lb_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, v, phi, ranges)
    return actuated_update(kind, e, theta, state, ip, fp, work, g, gains, h, v, act, u, clipped, counts)


@inline_kernel
def actuated_update(kind, e, theta, state, ip, fp, work, g, gains, h, v, act, u, clipped, counts):
    """The second half of :func:`lb_step_actuated` for the error ``e`` the update runs on (``r`` for the
    second-order law): map and clip ``v`` into ``u``, then :func:`lb_update` under the freeze rule."""
    if actuate(act, v, u, clipped, counts) and act.freeze:
        if act.mode == MAP_FULL:
            net_commit(kind, state, work)
            return np.sqrt(dot(theta, theta))
        for i in range(e.shape[0]):
            if clipped[i]:
                e[i] = 0.0
    return lb_update(kind, e, theta, state, ip, fp, work, g, gains, h)


@inline_kernel
def unpack(s):
    """The arrays of a :class:`KernelState` for :func:`lb_step`: ``(kind, theta, state, ip, fp, work, g, gains,
    ranges)`` (``phi`` stays in the record).  A compiled loop takes them out once, before its steps."""
    return s.kind, s.theta, s.state, s.ip, s.fp, s.work, s.g, s.gains, s.ranges
