"""The built-in two-link planar arm ``M(q) q̈ + C(q, q̇) q̇ + G(q) + F q̇ = τ`` (order 2).

Outputs ``x = [q1, q2, q̇1, q̇2]`` (rad, rad/s), inputs the joint torques ``τ1, τ2`` (N·m); the
model and its parameters are :mod:`plants.arm_model`.  The disturbance ``d(t)`` (2 channels: the
paper's ``d_amp cos(d_freq t)`` on both, or any kind of :mod:`plants.disturbance`) adds to the
accelerations, ``q̈ = M⁻¹(τ − C q̇ − G − F q̇) + d`` — the form ``q̈ = f(q, q̇) + B τ + d`` of the
second-order law with ``B = M(q)⁻¹``.  The torque is held over each step; ``integrator`` is
``"euler"`` or ``"rk4"`` (the project's one RK4, :func:`plants.rk4.rk4_stepper`, ``d`` at the stage
times) with ``n_substeps`` equal substeps, substep times ``t + s·hs`` from the index.  The arm FMUs
(``arm_fmi2``, ``arm_fmi3``) integrate the same formulas in the same order.

``drift(y)`` is the full state derivative with ``τ = 0``, ``d = 0``: ``[q̇; f(q, q̇)]`` (4,).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.jit import inline_kernel, kernel
from plants.arm_model import PARAM_NAMES, acceleration, arm_params, check_params
from plants.builtin import EULER, BuiltinPlant, integrator_code
from plants.disturbance import DisturbanceParams, disturbance_into, paper
from plants.rk4 import euler_update, rk4_stepper


class ArmParams(NamedTuple):
    """The arm's numbers for a compiled step: ``p`` (:data:`plants.arm_model.N_PARAMS`,), the disturbance,
    the solver."""

    p: np.ndarray
    dist: DisturbanceParams
    integrator: int
    n_sub: int


@inline_kernel
def _stage_slope(ctx, j, t, xs, k):
    """The derivative of the RK4 step: ``k = [q̇; q̈(τ) + d(t)]`` at ``xs``; ``ctx = (tau, ap, d)``."""
    tau, ap, d = ctx
    if j != 2:      # k3's time is k2's
        disturbance_into(ap.dist, t, d)
    acceleration(ap.p, xs, tau[0], tau[1], d, k)
    return 0


_rk4_step = rk4_stepper(_stage_slope)

#: ``d = 0`` of the drift (a constant of the compiled code: the fused loop's step makes no array).
_NO_D = np.zeros(2)


@inline_kernel
def arm_drift(ap, x, out):
    """``out = [q̇; f(q, q̇)]`` (4,), the drift at ``x = [q; q̇]`` (4,) with ``τ = 0``, ``d = 0``.

    What the Recorder compares with ``Φ̂`` (``rms_f``): the fused loop's; :meth:`ArmPlant.drift` is the
    same call interpreted (the generic loop compiles nothing for it).
    """
    acceleration(ap.p, x, 0.0, 0.0, _NO_D, out)


@kernel
def arm_advance(t, h, x, tau, ap, work):
    """Advance ``x`` (4,) in place from ``t`` to ``t + h`` with ``tau`` (2,) held.

    ``work`` (6, 4) scratch: ``k1``-``k4``, the stage point, ``d`` (its first two elements).
    """
    k1, k2, k3, k4, xs, d = work[0], work[1], work[2], work[3], work[4], work[5]
    hs = h / ap.n_sub
    for s in range(ap.n_sub):
        ts = t + s * hs
        disturbance_into(ap.dist, ts, d)
        acceleration(ap.p, x, tau[0], tau[1], d, k1)
        if ap.integrator == EULER:
            euler_update(x, hs, k1)
        else:
            _rk4_step((tau, ap, d), ts, hs, x, xs, k1, k2, k3, k4)


class ArmPlant(BuiltinPlant):
    """The two-link arm behind the :class:`plants.Plant` contract (``n_inputs = 2``, ``n_outputs = 4``).

    Parameters
    ----------
    params : array_like, shape (11,), optional
        :func:`plants.arm_model.arm_params` (default: its defaults, payload 1).
    x0 : array_like, shape (4,), optional
        Default initial state ``[q; q̇]`` for ``reset()`` (zeros).
    integrator : {"euler", "rk4"}
    n_substeps : int
    d_amp, d_freq : float
        Disturbance ``d(t) = d_amp cos(d_freq t)`` on both accelerations.
    disturbance : plants.disturbance.DisturbanceParams, optional
        Any other disturbance (2 channels); ``d_amp``, ``d_freq`` are then unused.
    """

    n = 4
    order = 2
    label = "arm plant"
    input_names = ("tau1", "tau2")
    output_names = ("q1", "q2", "dq1", "dq2")

    def __init__(self, params=None, x0=(0.0, 0.0, 0.0, 0.0), integrator: str = "rk4", n_substeps: int = 1,
                 d_amp: float = 0.1, d_freq: float = 0.5, disturbance: DisturbanceParams | None = None):
        code, self.n_substeps = integrator_code(integrator, n_substeps)
        self.p = arm_params() if params is None else np.array(params, dtype=float, copy=True)
        wrong = check_params(self.p)
        if wrong:
            raise ConfigError(f"arm plant parameters: {wrong}")
        self.integrator = integrator
        self.d_amp, self.d_freq = float(d_amp), float(d_freq)
        self.disturbance = paper(2, self.d_amp, self.d_freq) if disturbance is None else disturbance
        self.params = ArmParams(self.p, self.disturbance, code, self.n_substeps)
        self._work = np.zeros((6, 4))
        self._start(x0)

    @property
    def parameters(self) -> dict[str, float]:
        """The arm's parameters by name (:data:`plants.arm_model.PARAM_NAMES`)."""
        return dict(zip(PARAM_NAMES, self.p.tolist()))

    def advance(self, t: float, h: float, u) -> None:
        arm_advance(float(t), float(h), self._x, np.asarray(u, dtype=float), self.params, self._work)

    def drift(self, y) -> np.ndarray:
        out = np.empty(4)       # arm_drift, interpreted (no compile for the generic loop)
        acceleration.py_func(self.p, np.asarray(y, dtype=float), 0.0, 0.0, _NO_D, out)
        return out
