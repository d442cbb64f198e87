"""Per-channel stability margins of a linear rival: the loop broken at plant input ``i``, the others closed.

On the continuous design model ``ẋ = A x + B v`` in feedback with the law's continuous counterpart
(``y = D e + C z``, ``ż = A_c z + B_c e``, ``v = −y``; ``(A_c, B_c)`` the inverse of the zero-order
hold the design discretised with, ``logm([[A_z, B_z], [0, I]]) / h``, exact for the integrators and
the derivative filters; the gain of the schedule's first point).  Breaking input ``i``:
``v_j = −y_j`` for ``j ≠ i``, ``v_i = w``; ``L_i(s)`` is the transfer from ``w`` to ``y_i``, so that
closing ``w = −y_i`` gives the whole loop back.  ``control.stability_margins`` (SISO) gives the gain
margin (a factor; ``None`` when the phase never crosses −180°) and the phase margin (degrees;
``None`` when ``|L_i|`` never crosses 1), each the crossing python-control reports (the gain margin
closest to 1, the smallest phase margin).  Continuous rather than the sampled loop: python-control's
discrete margins are unreliable for poles near ``z = 1`` at ``h = 1e-3`` (its polynomial method
and its frequency-response fallback disagree with a dense sweep).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg


def broken_loop(A, B, law, i: int):
    """``L_i`` as a continuous ``control.StateSpace`` (module docstring); A, B the design model (n, n)."""
    n, nz = A.shape[0], law.nz
    Ac, Bc = continuous_controller(law)
    D, C = law.D[0], law.C
    S = np.eye(n)
    S[i, i] = 0.0
    AL = np.block([[A - B @ S @ D, -B @ S @ C], [Bc, Ac]])
    BL = np.concatenate([B[:, i], np.zeros(nz)])[:, None]
    CL = np.concatenate([D[i], C[i]])[None, :]
    return control.ss(AL, BL, CL, np.zeros((1, 1)))


def continuous_controller(law):
    """``(A_c, B_c)``: the continuous controller state equation whose zero-order hold at ``law.h`` is the law's."""
    nz, n = law.nz, law.n
    if nz == 0:
        return np.zeros((0, 0)), np.zeros((0, n))
    M = np.block([[law.A, law.B], [np.zeros((n, nz)), np.eye(n)]])
    L = np.real(scipy.linalg.logm(M)) / law.h
    return L[:nz, :nz], L[:nz, nz:]


def channel_margins(A, B, law) -> dict:
    """``{"gain_margin": [...], "phase_margin": [...]}`` per input channel (module docstring), JSON-ready."""
    gm, pm = [], []
    for i in range(A.shape[0]):
        GM, PM, _, w180, _, _ = control.stability_margins(broken_loop(A, B, law, i), returnall=True)
        # ω ≈ 0 is no crossing: an integrator's infinite gain there reads as a gain margin of ~0
        GM = np.asarray(GM)[(np.asarray(w180) > 1e-8) & np.isfinite(GM) & (np.asarray(GM) > 1e-12)]
        gm.append(float(GM[np.argmin(np.abs(np.log(GM)))]) if GM.size else None)
        PM = np.asarray(PM)
        pm.append(float(PM[np.argmin(np.abs(PM))]) if PM.size else None)
    return {"gain_margin": gm, "phase_margin": pm}
