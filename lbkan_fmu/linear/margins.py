"""Per-channel stability margins of a linear rival: the loop broken at plant input ``i``, the others closed.

The design model sampled at the control step (``control.c2d(ss(A, B, I, 0), h, "zoh")``:
``Φ``, ``Γ``) in feedback with the law as the loop steps it (``y = D e + C z``, ``z ← A_z z + B_z e``,
``v = −y``; the gain of the schedule's first point).  Breaking input ``i``: ``v_j = −y_j`` for
``j ≠ i``, ``v_i = w``; ``L_i(z)`` is the transfer from ``w`` to ``y_i``, so that closing
``w = −y_i`` gives the whole loop back.  ``control.stability_margins`` (SISO, discrete: frequencies
up to Nyquist) gives the gain margin (a factor; ``None`` when the phase never crosses −180°) and the
phase margin (degrees; ``None`` when ``|L_i|`` never crosses 1).
"""

from __future__ import annotations

import control
import numpy as np


def broken_loop(A, B, law, i: int):
    """``L_i`` as a discrete ``control.StateSpace`` (module docstring); A, B the continuous model (n, n)."""
    n = A.shape[0]
    sysd = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, n))), law.h, "zoh")
    Phi, Gam = np.asarray(sysd.A), np.asarray(sysd.B)
    D, C = law.D[0], law.C
    S = np.eye(n)
    S[i, i] = 0.0
    AL = np.block([[Phi - Gam @ S @ D, -Gam @ S @ C], [law.B, law.A]])
    BL = np.concatenate([Gam[:, i], np.zeros(law.nz)])[:, None]
    CL = np.concatenate([D[i], C[i]])[None, :]
    return control.ss(AL, BL, CL, np.zeros((1, 1)), law.h)


def _finite(v):
    v = float(v)
    return v if np.isfinite(v) else None


def channel_margins(A, B, law) -> dict:
    """``{"gain_margin": [...], "phase_margin": [...]}`` per input channel (module docstring), JSON-ready."""
    gm, pm = [], []
    for i in range(A.shape[0]):
        g, p, *_ = control.stability_margins(broken_loop(A, B, law, i))
        gm.append(_finite(g))
        pm.append(_finite(p))
    return {"gain_margin": gm, "phase_margin": pm}
