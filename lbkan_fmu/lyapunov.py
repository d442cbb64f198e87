"""One control step of any Lyapunov-based network controller, compiled.

``lb_step`` is the whole per-sample algorithm of SPEC §4 for every network
kind: evaluate ``Φ̂``, apply the control law, form ``Φ̂'ᵀ e`` and take the
projected Euler step of ``θ̂``.  Only the network kernels differ between
kinds, selected by an integer so that a single compiled loop (the fused fast
path, the Monte Carlo batch) can drive any of them.

Kernel ABI shared by every network kind: ``ip`` (int64) and ``fp``
(float64) describe the architecture, ``work`` is scratch the forward pass
fills for the backward pass, ``state`` holds recurrent state carried between
steps (empty for feed-forward networks).  ``gains = [k_e, k_s, γ, θ̄]``.
"""

from __future__ import annotations

from lbkan_fmu.jit import inline_kernel, kernel

from lbkan_fmu.kan_kernels import kan_forward, kan_vjp
from lbkan_fmu.law import control_law, projected_euler_update

KIND_KAN = 0

#: Index of each gain in the ``gains`` array.
K_E, K_S, GAMMA, THETA_BAR = 0, 1, 2, 3


@inline_kernel
def net_forward(kind, x, theta, state, ip, fp, work, phi):
    """``phi = Φ̂(x, θ)`` for the network ``kind``; fills ``work``."""
    if kind == KIND_KAN:
        kan_forward(x, theta, ip, fp, work, phi)
    else:
        raise ValueError("unknown network kind")


@inline_kernel
def net_vjp(kind, e, theta, state, ip, fp, work, g):
    """``g = Φ̂'ᵀ e`` at the point of the last :func:`net_forward`."""
    if kind == KIND_KAN:
        kan_vjp(e, theta, ip, fp, work, g)
    else:
        raise ValueError("unknown network kind")


@inline_kernel
def net_commit(kind, state, work):
    """Carry recurrent state to the next step (no-op for feed-forward kinds)."""
    return


@kernel
def lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi):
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
        Scratch for ``Φ̂'ᵀ e``.
    e : ndarray, shape (n,)
        Output: the tracking error ``x − xd``.
    gains : ndarray, shape (4,)
    h : float
        Control step.
    u, phi : ndarray, shape (n,)
        Outputs: the control input and ``Φ̂(x_k, θ̂_k)``.

    Returns
    -------
    float
        ``‖θ̂_{k+1}‖``.
    """
    net_forward(kind, x, theta, state, ip, fp, work, phi)
    for i in range(x.shape[0]):
        e[i] = x[i] - xd[i]
    control_law(phi, e, xd_dot, gains[K_E], gains[K_S], u)
    net_vjp(kind, e, theta, state, ip, fp, work, g)
    net_commit(kind, state, work)
    return projected_euler_update(theta, g, gains[GAMMA], h, gains[THETA_BAR])
