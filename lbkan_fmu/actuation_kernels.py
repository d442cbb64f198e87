"""The kernel that maps and clips (:mod:`lbkan_fmu.actuation`), and the shells that use it.

:func:`actuate` is the one place the map and the limits are applied: by the
compiled Lyapunov step (:func:`lbkan_fmu.lyapunov.lb_step_actuated`) and, for
every other controller, by :class:`ActuatedController`;
:class:`InputMappedPlant` is the plant as seen in ``v`` (what the LQR is
designed on).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.actuation import MAP_DIAG, MAP_FULL, Actuation
from lbkan_fmu.jit import inline_kernel, kernel


@inline_kernel
def actuate(a, v, u, clipped, counts):
    """``u`` = the map of ``v`` clipped to ``[a.lo, a.hi]``; return the number of clipped channels.

    Parameters
    ----------
    a : ActuationParams
    v : ndarray, shape (n_u,)
    u : ndarray, shape (n_u,)
        Output: the input to apply.
    clipped : ndarray of bool, shape (n_u,)
        Output: which channels were clipped.
    counts : ndarray of int64, shape (n_u + 1,)
        Clipped samples per channel, and (last) samples with any channel clipped; incremented.
    """
    n = u.shape[0]
    if a.mode == MAP_FULL:
        for i in range(n):
            s = a.offset[i]
            for j in range(n):
                s += a.binv[i, j] * v[j]
            u[i] = s
    elif a.mode == MAP_DIAG:
        for i in range(n):
            u[i] = a.scale[i] * v[i] + a.offset[i]
    else:
        for i in range(n):
            u[i] = v[i]
    c = 0
    for i in range(n):
        if u[i] < a.lo[i]:
            u[i] = a.lo[i]
        elif u[i] > a.hi[i]:
            u[i] = a.hi[i]
        else:
            clipped[i] = False
            continue
        clipped[i] = True
        counts[i] += 1
        c += 1
    if c:
        counts[n] += 1
    return c


@kernel
def actuate_step(a, v, u, clipped, counts):
    """:func:`actuate` callable from Python (one compiled call per step)."""
    return actuate(a, v, u, clipped, counts)


class ActuatedController:
    """A controller whose output ``v`` goes through an :class:`Actuation`; meets the controller contract.

    ``step`` returns the input to apply, ``u`` (n_u,); ``v`` is the
    controller's own output of the last step, ``clipped`` (n_u,) which
    channels the limits cut, ``counts`` (n_u + 1,) the clipped samples per
    channel and in all.  A controller with ``step_actuated`` (the
    Lyapunov-based ones) maps and clips inside its own compiled step, so that
    the update of the same step knows the clipped channels; for the others
    (LQR, constant, FMU controller) the map and the limits follow the step.

    Attributes
    ----------
    limits_inside : bool
        Whether the inner controller applies the map and the limits in its own
        step (``step_actuated``): what a compiled loop needs to drive it.
    """

    def __init__(self, inner, actuation: Actuation):
        self.inner = inner
        self.name, self.n = inner.name, inner.n
        self.actuation = actuation
        self.params = actuation.params
        n_u = actuation.n_u
        self.u = np.zeros(n_u)
        self.v = np.zeros(n_u)
        self.clipped = np.zeros(n_u, dtype=np.bool_)
        self.counts = np.zeros(n_u + 1, dtype=np.int64)
        self.limits_inside = hasattr(inner, "step_actuated")

    def reset(self, theta0=None) -> None:
        self.inner.reset(theta0)
        self.counts[:] = 0
        self.clipped[:] = False

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if self.limits_inside:
            self.v = self.inner.step_actuated(t, x, xd, xd_dot, self.params, self.u, self.clipped, self.counts)
        else:
            self.v = self.inner.step(t, x, xd, xd_dot)
            actuate_step(self.params, self.v, self.u, self.clipped, self.counts)
        return self.u

    @property
    def sample(self):
        return self.inner.sample

    @property
    def phi_hat(self):
        return self.inner.phi_hat

    @property
    def theta_norm(self) -> float:
        return self.inner.theta_norm

    def get_params(self) -> np.ndarray:
        return self.inner.get_params()

    def set_params(self, theta) -> None:
        self.inner.set_params(theta)

    def clipped_summary(self) -> dict:
        """``clipped_samples`` (samples with any input clipped) and ``clipped_per_input``, for the summary."""
        return {"clipped_samples": int(self.counts[-1]), "clipped_per_input": self.counts[:-1].tolist()}


class InputMappedPlant:
    """A plant seen through the input map (no limits): ``step(t, h, v)`` applies ``u = map(v)``.

    What a model-based design (the LQR's finite-difference linearisation)
    sees, so that its output is ``v`` like every other controller's.  Every
    other attribute is the plant's own.
    """

    def __init__(self, plant, actuation: Actuation):
        p = actuation.params
        self._plant = plant
        self._params = p._replace(lo=np.full(actuation.n_u, -np.inf), hi=np.full(actuation.n_u, np.inf))
        self._u = np.zeros(actuation.n_u)
        self._clipped = np.zeros(actuation.n_u, dtype=np.bool_)
        self._counts = np.zeros(actuation.n_u + 1, dtype=np.int64)

    def step(self, t, h, v):
        actuate_step(self._params, np.asarray(v, dtype=float), self._u, self._clipped, self._counts)
        return self._plant.step(t, h, self._u)

    def __getattr__(self, name):
        return getattr(self._plant, name)
