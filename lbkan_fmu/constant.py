"""The observe-only controller: the plant's inputs held at zero or at given constants.

``[controller] kind = "none"`` runs any plant — an FMU without inputs, or one
a user first wants to run and look at — through the same master, observers
and result files as a closed loop.  It meets the controller contract
(:mod:`lbkan_fmu.protocol`) with one stated difference: ``n`` is the state
dimension the observers see, and ``step`` returns ``n_u`` values, one per
plant input, which may differ from ``n`` (zero inputs, or more inputs than
measured states).  It has no parameters and no estimate (``phi_hat`` None).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.protocol import Sample


class WithoutParams:
    """The parameter half of the controller contract for a controller without ``θ̂`` (items 4-5).

    ``who`` names the controller in the error of a non-empty ``set_params``."""

    who = "the controller"

    @property
    def theta_norm(self) -> float:
        return 0.0

    def get_params(self) -> np.ndarray:
        return np.zeros(0)

    def set_params(self, theta) -> None:
        if np.shape(theta) != (0,):
            raise ValueError(f"{self.who} has no parameters, got shape {np.shape(theta)}")


class ConstantInput(WithoutParams):
    """``u = u_const`` at every step.

    Parameters
    ----------
    n : int
        State dimension (what the plant measures; may be 0).
    u_const : array_like, shape (n_u,)
        The held input, one value per plant input (zeros for zero input).
    """

    name = "none"
    who = "the observe-only controller"

    def __init__(self, n: int, u_const):
        self.n = int(n)
        u = np.array(u_const, dtype=float).reshape(-1)
        if not np.all(np.isfinite(u)):
            raise ValueError(f"u_const must be finite, got {u.tolist()}")
        self.n_u = u.size
        self._u0 = u
        self._u = u.copy()
        self._ready = False
        self._sample = Sample.estimate_only(None)

    def reset(self, theta0=None) -> None:
        if theta0 is not None and np.size(theta0):
            raise ValueError("the observe-only controller has no parameters")
        self._u[:] = self._u0      # the master may not write into it, but a fresh copy costs nothing here
        self._ready = True

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if not self._ready:
            raise RuntimeError("ConstantInput: step() before reset()")
        return self._u

    @property
    def sample(self) -> Sample:
        return self._sample

    @property
    def phi_hat(self):
        return None

