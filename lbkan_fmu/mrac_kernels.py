"""The compiled step of direct model-reference adaptive control (:mod:`lbkan_fmu.mrac`, docs/guide/adaptive-rivals.md).

One sample ``k`` (``n`` states and inputs, ``q = 2n + nφ`` stacked regressor rows):

1. at the first sample after a reset ``xm ← x`` (the reference model starts where the plant is);
2. ``e = x − xd`` (the loop's tracking error, output), ``em = x − xm`` (the adaptation's error);
3. ``r = Bm⁻¹ ẋd − Bm⁻¹Am xd``, ``ω = [x; r; φ(x)]`` with ``φ = [x; 1]``, ``[1]`` or nothing;
4. ``v = Θᵀ ω`` with ``Θ = [Kx; Kr; θ]`` (q, n); ``Φ̂ = Am x − B (v − Krᵀ r)`` (output ``phi``);
5. ``s = Bᵀ P em``; ``τ = −Γ ω sᵀ`` (``Γ = diag(γ_i)`` per row); when ``‖Θ‖ ≥ θ̄`` (:data:`ON_BALL`) and ``⟨Θ, τ⟩ > 0``
   ``τ ← τ − (⟨Θ, τ⟩ / ⟨Θ, ΓΘ⟩) ΓΘ`` (the projection of Ioannou & Sun with a weighted Γ; with
   ``Γ = γI`` :func:`lbkan_fmu.law.project`); ``Θ ← Θ + h τ``, then onto the ball
   (:func:`lbkan_fmu.law.rescale_to_ball`);
6. ``xm ← Φm xm + Γm r`` (the reference model over the step with ``r`` held: ``Φm = e^{Am h}``,
   ``Γm = ∫₀ʰ e^{Am s} ds Bm``, so ``xm`` is exact for a held ``r``);
7. the model-following error sums: ``‖em‖²`` over every sample and over ``k ≥ k_steady``.

Arrays (built by :class:`lbkan_fmu.mrac.MRACController`):

- ``theta`` (q·n,): ``Θ`` row-major; ``g`` unused;
- ``ip`` = ``[n, nφ, x in φ (0/1), k_steady]``;
- ``fp`` = the n×n blocks ``Am``, ``Bm⁻¹``, ``Bm⁻¹Am``, ``BᵀP``, ``B``, ``Φm``, ``Γm`` (:data:`FP_BLOCKS`,
  each row-major), then ``γ_i`` (q,);
- ``state`` = ``[started, k, Σ‖em‖², Σ_ss ‖em‖², n_ss, xm (n)]``;
- ``work`` = ``em (n), r (n), ω (q), s (n)``;
- ``gains[3]`` = ``θ̄`` (the other three entries unused).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.actuation import MAP_FULL
from lbkan_fmu.actuation_kernels import actuate
from lbkan_fmu.jit import inline_kernel, step_kernel
from lbkan_fmu.law import THETA_BAR, dot, rescale_to_ball
# ``‖Θ‖² ≥ ON_BALL·θ̄²`` is on the ball: after the rescale ``‖Θ‖`` is θ̄ to rounding, either side, and the
# projection should not flip with the last bit.
from lbkan_fmu.mrac_design import ON_BALL

#: The n×n blocks at the head of ``fp``, in order (index ``i`` starts at ``i·n²``).
FP_BLOCKS = ("am", "bm_inv", "bm_inv_am", "bt_p", "b", "phi_m", "gamma_m")
AM, BM_INV, BM_INV_AM, BT_P, B, PHI_M, GAMMA_M = range(len(FP_BLOCKS))
#: Slots of ``state`` before ``xm``.
STARTED, STEP, EM2, EM2_SS, N_SS, XM = range(6)


@inline_kernel
def _matvec(fp, block, n, x, out, sign, add):
    """``out (+)= sign · M x`` for the block ``M`` of ``fp`` (added when ``add``, else assigned)."""
    base = block * n * n
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += fp[base + i * n + j] * x[j]
        if add:
            out[i] += sign * s
        else:
            out[i] = sign * s


@inline_kernel
def mrac_law(x, xd, xd_dot, theta, state, ip, fp, work, e, v, phi):
    """Items 1-4 of the module docstring: ``e``, ``em``, ``r``, ``ω`` into ``work``, ``v`` and ``phi``."""
    n, nphi, with_x = ip[0], ip[1], ip[2]
    q = 2 * n + nphi
    em, r, om = work[:n], work[n:2 * n], work[2 * n:2 * n + q]
    if state[STARTED] == 0.0:
        for i in range(n):
            state[XM + i] = x[i]
        state[STARTED] = 1.0
    for i in range(n):
        e[i] = x[i] - xd[i]
        em[i] = x[i] - state[XM + i]
    _matvec(fp, BM_INV, n, xd_dot, r, 1.0, False)
    _matvec(fp, BM_INV_AM, n, xd, r, -1.0, True)
    for i in range(n):
        om[i] = x[i]
        om[n + i] = r[i]
    if with_x:
        for i in range(n):
            om[2 * n + i] = x[i]
    if nphi > n * with_x:
        om[q - 1] = 1.0
    # v = Θᵀω; phi first holds Krᵀr so that the feedback part w = v − Krᵀr needs no scratch.
    for j in range(n):
        s = 0.0
        kr = 0.0
        for i in range(q):
            t = theta[i * n + j] * om[i]
            s += t
            if n <= i < 2 * n:
                kr += t
        v[j] = s
        phi[j] = s - kr
    # Φ̂ = Am x − B w, with w in phi.
    s_ = work[2 * n + q:3 * n + q]
    for i in range(n):
        s_[i] = phi[i]
    _matvec(fp, AM, n, x, phi, 1.0, False)
    base = B * n * n
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += fp[base + i * n + j] * s_[j]
        phi[i] -= acc


@inline_kernel
def mrac_update(theta, ip, fp, work, gains, h, clipped, skip_clipped):
    """Item 5: the projected Euler step of ``Θ``; channels with ``clipped[j]`` left out when ``skip_clipped``."""
    n, nphi = ip[0], ip[1]
    q = 2 * n + nphi
    em, om, s = work[:n], work[2 * n:2 * n + q], work[2 * n + q:3 * n + q]
    _matvec(fp, BT_P, n, em, s, 1.0, False)
    if skip_clipped:
        for j in range(n):
            if clipped[j]:
                s[j] = 0.0
    gam = fp[7 * n * n:7 * n * n + q]
    theta_bar = gains[THETA_BAR]
    n2 = dot(theta, theta)
    c = 0.0
    if n2 >= ON_BALL * theta_bar * theta_bar:
        tt = 0.0        # ⟨Θ, τ⟩ = −Σ_i γ_i ω_i Σ_j Θ_ij s_j
        tgt = 0.0       # ⟨Θ, ΓΘ⟩
        for i in range(q):
            row = 0.0
            sq = 0.0
            for j in range(n):
                row += theta[i * n + j] * s[j]
                sq += theta[i * n + j] * theta[i * n + j]
            tt -= gam[i] * om[i] * row
            tgt += gam[i] * sq
        if tt > 0.0 and tgt > 0.0:
            c = tt / tgt
    for i in range(q):
        a = h * gam[i]
        b = a * om[i]
        for j in range(n):
            theta[i * n + j] += -b * s[j] - a * c * theta[i * n + j]
    return rescale_to_ball(theta, theta_bar)


@inline_kernel
def mrac_advance(state, ip, fp, work):
    """Items 6-7: the model-following sums of this sample's ``em``, ``xm`` one step on, the step count."""
    n = ip[0]
    em, r = work[:n], work[n:2 * n]
    em2 = 0.0
    for i in range(n):
        em2 += em[i] * em[i]
    state[EM2] += em2
    if state[STEP] >= ip[3]:
        state[EM2_SS] += em2
        state[N_SS] += 1.0
    state[STEP] += 1.0
    xm = state[XM:XM + n]
    om = work[2 * n:3 * n]        # ω's x rows are rewritten next step: scratch for the old xm
    for i in range(n):
        om[i] = xm[i]
    _matvec(fp, PHI_M, n, om, xm, 1.0, False)
    _matvec(fp, GAMMA_M, n, r, xm, 1.0, True)


@step_kernel
def mrac_step(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi):
    """One MRAC sample (module docstring): ``u``, ``e``, ``phi`` out, ``theta`` and ``state`` updated.

    Arguments as :func:`lbkan_fmu.lyapunov.lb_step` (``g`` unused).  Returns ``‖Θ_{k+1}‖``.
    """
    mrac_law(x, xd, xd_dot, theta, state, ip, fp, work, e, u, phi)
    tn = mrac_update(theta, ip, fp, work, gains, h, u, False)     # (u stands in for the unread ``clipped``)
    mrac_advance(state, ip, fp, work)
    return tn


@step_kernel
def mrac_step_actuated(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, act, u, clipped, counts):
    """:func:`mrac_step` with the input map and limits inside: the law gives ``v``, ``u`` = map and clip.

    Under ``freeze`` a clipped channel ``j`` of a diagonal (or no) map leaves column ``j`` of ``Θ``
    unchanged this step (``s_j = 0``); with a full ``B`` the whole update pauses while any channel
    is clipped.  The reference model and its sums advance either way.
    """
    mrac_law(x, xd, xd_dot, theta, state, ip, fp, work, e, v, phi)
    if actuate(act, v, u, clipped, counts) and act.freeze:
        if act.mode == MAP_FULL:
            tn = np.sqrt(dot(theta, theta))
        else:
            tn = mrac_update(theta, ip, fp, work, gains, h, clipped, True)
    else:
        tn = mrac_update(theta, ip, fp, work, gains, h, clipped, False)
    mrac_advance(state, ip, fp, work)
    return tn
