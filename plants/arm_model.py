"""The rigid-body model of the two-link planar arm: ``M(q)``, ``C(q, q̇)``, ``G(q)`` as pure functions.

The arm moves in a vertical plane; ``q1`` is the angle of link 1 from the horizontal, ``q2`` the
angle of link 2 relative to link 1 (rad), gravity ``g`` acts along −y.  Each link ``i`` has mass
``m_i``, moment of inertia ``I_i`` about its centre of mass, its centre of mass at ``lc_i`` from its
joint; ``l1`` is the length of link 1 (link 2's length does not enter the dynamics).  The payload
factor ``payload`` scales link 2's mass (a point mass at its centre of mass: ``I2`` unchanged), so
the true arm of a scenario is the nominal one with ``payload ≠ 1``.  With ``m̄2 = payload·m2``,
``c2 = cos q2``, ``s2 = sin q2``, ``h = m̄2 l1 lc2 s2``::

    M11 = I1 + m1 lc1² + I2 + m̄2 (l1² + lc2² + 2 l1 lc2 c2)
    M12 = M21 = I2 + m̄2 (lc2² + l1 lc2 c2)
    M22 = I2 + m̄2 lc2²
    C(q, q̇) = [[−h q̇2, −h (q̇1 + q̇2)], [h q̇1, 0]]      (Ṁ − 2C skew-symmetric)
    G1 = (m1 lc1 + m̄2 l1) g cos q1 + m̄2 lc2 g cos(q1 + q2)
    G2 = m̄2 lc2 g cos(q1 + q2)
    F  = diag(fv1, fv2)                                    (viscous friction)

and the arm ``M(q) q̈ + C(q, q̇) q̇ + G(q) + F q̇ = τ``.  :func:`acceleration` solves it for ``q̈``
by Cramer's rule (``det M = M11 M22 − M12²``), the expressions spelled exactly as the arm FMU's C
code (``fmus/src/arm/model.c``) spells them, so the two agree to rounding.

The parameters travel as one float array ``p`` (:data:`N_PARAMS`,) indexed by the constants below
(the order of the FMU's parameters after ``d_amp``, ``d_freq``); :func:`arm_params` makes it.  The
functions are numba kernels callable from Python too (a controller given the nominal model calls
them interpreted, :func:`nominal_terms`).
"""

from __future__ import annotations

import numpy as np

from fmus.models import ARM_PARAMS
from lbkan_fmu.jit import inline_kernel

#: The parameters, in the order of ``p`` (and of the arm FMU's parameters, whose table in
#: :mod:`fmus.models` is the one source of names, defaults, units), with their defaults: a 1 kg,
#: 0.5 m first link and a 0.8 kg second link, centres of mass near mid-length, slender-rod inertias
#: rounded, light viscous friction.
PARAM_NAMES = tuple(p.name for p in ARM_PARAMS)
DEFAULTS = tuple(p.start for p in ARM_PARAMS)
M1, M2, L1, LC1, LC2, I1, I2, G, FV1, FV2, PAYLOAD = range(11)
N_PARAMS = len(PARAM_NAMES)
assert PARAM_NAMES == ("m1", "m2", "l1", "lc1", "lc2", "i1", "i2", "g", "fv1", "fv2", "payload")


def arm_params(**values) -> np.ndarray:
    """The parameter array ``p`` (:data:`N_PARAMS`,): :data:`DEFAULTS` with ``values`` by name."""
    unknown = sorted(set(values) - set(PARAM_NAMES))
    if unknown:
        raise KeyError(f"unknown arm parameter {unknown[0]!r}; valid: {', '.join(PARAM_NAMES)}")
    return np.array([float(values.get(k, d)) for k, d in zip(PARAM_NAMES, DEFAULTS)])


def check_params(p) -> str:
    """``""`` when ``p`` is an arm (masses, inertias, lengths > 0, friction, g >= 0), else what is wrong."""
    p = np.asarray(p, dtype=float)
    if p.shape != (N_PARAMS,) or not np.all(np.isfinite(p)):
        return f"expected {N_PARAMS} finite numbers ({', '.join(PARAM_NAMES)})"
    for k in (M1, M2, L1, LC1, LC2, I1, I2, PAYLOAD):
        if not p[k] > 0:
            return f"{PARAM_NAMES[k]} must be > 0, got {p[k]}"
    for k in (G, FV1, FV2):
        if not p[k] >= 0:
            return f"{PARAM_NAMES[k]} must be >= 0, got {p[k]}"
    return ""


@inline_kernel
def mass_matrix(p, q, out):
    """``out = M(q)`` (2, 2), symmetric positive definite."""
    m2 = p[M2] * p[PAYLOAD]
    l1, lc2 = p[L1], p[LC2]
    c2 = np.cos(q[1])
    out[0, 0] = p[I1] + p[M1] * p[LC1] * p[LC1] + p[I2] + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2)
    out[0, 1] = p[I2] + m2 * (lc2 * lc2 + l1 * lc2 * c2)
    out[1, 0] = out[0, 1]
    out[1, 1] = p[I2] + m2 * lc2 * lc2


@inline_kernel
def coriolis_matrix(p, q, qd, out):
    """``out = C(q, q̇)`` (2, 2), the Christoffel form (``Ṁ − 2C`` skew-symmetric)."""
    h = p[M2] * p[PAYLOAD] * p[L1] * p[LC2] * np.sin(q[1])
    out[0, 0] = -h * qd[1]
    out[0, 1] = -h * (qd[0] + qd[1])
    out[1, 0] = h * qd[0]
    out[1, 1] = 0.0


@inline_kernel
def gravity(p, q, out):
    """``out = G(q)`` (2,), the gradient of the potential energy."""
    m2 = p[M2] * p[PAYLOAD]
    g12 = m2 * p[LC2] * p[G] * np.cos(q[0] + q[1])
    out[0] = (p[M1] * p[LC1] + m2 * p[L1]) * p[G] * np.cos(q[0]) + g12
    out[1] = g12


@inline_kernel
def acceleration(p, x, tau1, tau2, d, k):
    """``k = [q̇; q̈ + d]`` (4,) for the state ``x = [q; q̇]`` (4,), torques ``τ`` and a disturbance ``d`` (2,).

    ``q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − G(q) − F q̇)``; the FMU's C code (``model_rhs``) in the same order.
    ``k`` may not be ``x``.
    """
    m2 = p[M2] * p[PAYLOAD]
    l1, lc2, w1, w2 = p[L1], p[LC2], x[2], x[3]
    c2 = np.cos(x[1])
    s2 = np.sin(x[1])
    a11 = p[I1] + p[M1] * p[LC1] * p[LC1] + p[I2] + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2)
    a12 = p[I2] + m2 * (lc2 * lc2 + l1 * lc2 * c2)
    a22 = p[I2] + m2 * lc2 * lc2
    h = m2 * l1 * lc2 * s2
    g12 = m2 * lc2 * p[G] * np.cos(x[0] + x[1])
    g1 = (p[M1] * p[LC1] + m2 * l1) * p[G] * np.cos(x[0]) + g12
    b1 = tau1 + h * w2 * (2.0 * w1 + w2) - g1 - p[FV1] * w1
    b2 = tau2 - h * w1 * w1 - g12 - p[FV2] * w2
    det = a11 * a22 - a12 * a12
    k[0] = w1
    k[1] = w2
    k[2] = (a22 * b1 - a12 * b2) / det + d[0]
    k[3] = (a11 * b2 - a12 * b1) / det + d[1]


def nominal_terms(p, x) -> tuple[np.ndarray, np.ndarray]:
    """``(M(q), C(q, q̇) q̇ + G(q) + F q̇)`` of the model ``p`` at ``x = [q; q̇]`` (4,), for a controller.

    Interpreted (the kernels' Python functions): called once a step from Python, no compile needed.
    """
    p = np.asarray(p, dtype=float)
    q, qd = x[:2], x[2:]
    m, c, g = np.empty((2, 2)), np.empty((2, 2)), np.empty(2)
    mass_matrix.py_func(p, q, m)
    coriolis_matrix.py_func(p, q, qd, c)
    gravity.py_func(p, q, g)
    return m, c @ qd + g + np.array([p[FV1], p[FV2]]) * qd
