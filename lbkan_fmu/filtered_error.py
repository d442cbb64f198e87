"""One control step of the second-order (filtered-error) law, compiled (docs/method.md, second-order plants).

For ``q̈ = f(q, q̇) + B τ + d`` with ``x = [q; q̇]`` measured (n positions, n inputs):

    e = q − qd,   r = ė + α e,   v = q̈d − α ė − Φ̂(ζ, θ̂) − k_r r − e − k_s sgn(r),   θ̂̇ = proj(Γ Φ̂'ᵀ r)

and ``τ = B⁻¹ v`` by the input map (:mod:`lbkan_fmu.actuation`), as for the first-order law.  The
network kernels, the projection and the Euler step are :mod:`lbkan_fmu.lyapunov`'s (shared, not
copied): only the law around them differs, the update runs on ``r`` where the first-order one runs on ``e``.

The arguments are :func:`lbkan_fmu.lyapunov.lb_step`'s (one ABI for :mod:`lbkan_fmu.control_step`),
with the network ``kind`` (:mod:`lbkan_fmu.networks.kinds`; the dispatch subtracts ``KIND_ORDER2``) and:

- ``x``, ``xd``, ``xd_dot`` (2n,): ``[q; q̇]``, ``[qd; q̇d]``, ``[q̇d; q̈d]``;
- ``e`` (2n,), out: ``[e; r]``, the position error then the filtered error;
- ``u``, ``phi`` (n,), out: the law's ``v`` and ``Φ̂(ζ_k, θ̂_k)``;
- ``gains`` (5 + n,): ``[k_r, k_s, γ, θ̄, w, α_1 … α_n]`` with ``w = len(ζ)/n`` (2: ``ζ = [q; q̇]``,
  5: ``ζ = [q; q̇; qd; q̇d; q̈d]``); ``γ = 0`` holds ``θ̂`` at ``θ̂(0)`` (``[controller] adapt = false``:
  the update adds exact zeros);
- ``work``: the network's work array followed by ``w n`` floats that hold ζ.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.law import K_E, K_S
from lbkan_fmu.lyapunov import actuated_update, lb_update, net_forward, net_track_ranges

#: Index in ``gains`` of ``w = len(ζ)/n`` and of ``α_1`` (module docstring).
ZETA_WIDTH, ALPHA = 4, 5


@inline_kernel
def lb2_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, v, phi, ranges):
    """ζ, ``Φ̂(ζ)``, the node ranges, ``[e; r]`` and the law's ``v`` (module docstring)."""
    n = v.shape[0]
    w = int(gains[ZETA_WIDTH]) * n
    zeta = work[work.shape[0] - w:]
    for i in range(2 * n):
        zeta[i] = x[i]
    if w > 2 * n:                   # ζ = [q; q̇; qd; q̇d; q̈d]
        for i in range(2 * n):
            zeta[2 * n + i] = xd[i]
        for i in range(n):
            zeta[4 * n + i] = xd_dot[n + i]
    net_forward(kind, zeta, theta, state, ip, fp, work, phi)
    net_track_ranges(kind, ip, work, ranges)
    k_r, k_s = gains[K_E], gains[K_S]
    for i in range(n):
        ei = x[i] - xd[i]
        ed = x[n + i] - xd[n + i]
        a = gains[ALPHA + i]
        ri = ed + a * ei
        e[i] = ei
        e[n + i] = ri
        v[i] = xd_dot[n + i] - a * ed - phi[i] - k_r * ri - ei - k_s * np.sign(ri)


@step_kernel
def lb2_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges):
    """One sample of the second-order law; ``θ̂``, ``state`` updated in place; returns ``‖θ̂_{k+1}‖``.

    Arguments: the module docstring (``u`` the law's ``v``, ``τ`` when the input map is the identity).
    """
    lb2_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, u, phi, ranges)
    n = u.shape[0]
    return lb_update(kind, e[n:2 * n], theta, state, ip, fp, work, g, gains, h)


@step_kernel
def lb2_step_actuated(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, ranges, act, u,
                      clipped, counts):
    """:func:`lb2_step` with the input map ``τ = B⁻¹ v`` and the limits inside the step.

    As :func:`lbkan_fmu.lyapunov.lb_step_actuated`, the freeze rule acting on ``r``: a clipped channel's
    ``r_i`` is left out of ``Φ̂'ᵀ r`` (``e`` then holds ``[e; r]`` with those ``r_i`` zeroed).
    """
    lb2_law(kind, x, xd, xd_dot, theta, state, ip, fp, work, e, gains, v, phi, ranges)
    n = v.shape[0]
    return actuated_update(kind, e[n:2 * n], theta, state, ip, fp, work, g, gains, h, v, act, u, clipped, counts)
