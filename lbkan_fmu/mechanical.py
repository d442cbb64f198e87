"""The classical rivals for mechanical (order-2) plants: computed torque and PD + feedforward.

Both meet the controller contract for order 2 (:mod:`lbkan_fmu.protocol`, item 6): ``n`` inputs,
``step(t, x, xd, xd_dot)`` with ``x = [q; q̇]``, ``xd = [qd; q̇d]``, ``xd_dot = [q̇d; q̈d]`` (2n,),
returning n values.  With ``e = q − qd``, ``ė = q̇ − q̇d`` and diagonal gains ``K_p``, ``K_d``:

* **computed torque** with a nominal model ``M̂(q)``, ``ĥ(q, q̇) = Ĉ(q, q̇) q̇ + Ĝ(q) + F̂ q̇``:
  ``τ = M̂(q) (q̈d − K_d ė − K_p e) + ĥ(q, q̇)``.  With the exact model the error obeys
  ``ë + K_d ė + K_p e = 0`` joint by joint; its estimate of the drift ``f = −M⁻¹(C q̇ + G + F q̇)``
  is the nominal one, ``Φ̂ = −M̂⁻¹ ĥ`` (so ``rms_f`` measures the model error);
* **PD + feedforward** on ``[q; q̇]``: ``v = q̈d − K_d ė − K_p e``, the law for the double integrator
  ``q̈ = v`` — the plant's input map (``[plant] input_matrix``, e.g. ``B = M̂(q_home)⁻¹`` for an arm:
  ``τ = B⁻¹ v``) turns it into forces or torques; no drift model, ``phi_hat = 0`` (as the linear
  rivals without a model: ``rms_f`` is then the rms of the drift itself).

Gains: given (``kp``, ``kd``), or from a bandwidth ``ω`` (rad/s) and damping ratio ``ζ`` per joint,
``K_p = ω²``, ``K_d = 2 ζ ω`` (:func:`gains_from_bandwidth`): the error's characteristic
polynomial ``s² + 2ζω s + ω²``.  This module imports no plant: the nominal model is a function
handed in by the composition root (``cosim.run``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lbkan_fmu.constant import WithoutParams
from lbkan_fmu.protocol import Sample


def gains_from_bandwidth(bandwidth, damping, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(K_p, K_d) = (ω², 2ζω)`` per joint (n,) from ``ω`` and ``ζ`` (one value or n each, > 0)."""
    w = np.broadcast_to(np.asarray(bandwidth, dtype=float), (n,)).copy()
    z = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
    if not (np.all(w > 0) and np.all(z > 0)):
        raise ValueError(f"bandwidth and damping must be > 0, got {w.tolist()}, {z.tolist()}")
    return w * w, 2.0 * z * w


class _SecondOrderShell(WithoutParams):
    """The life cycle shared by the two laws: gains, ``reset`` before ``step``, no parameters."""

    order = 2

    def __init__(self, name: str, kp, kd):
        self.name = name
        self.kp = np.array(kp, dtype=float).reshape(-1)
        self.kd = np.array(kd, dtype=float).reshape(-1)
        if self.kp.shape != self.kd.shape or not (np.all(self.kp > 0) and np.all(self.kd > 0)):
            raise ValueError(f"{name}: kp and kd must be n values > 0 each, got {self.kp.tolist()}, "
                             f"{self.kd.tolist()}")
        self.n = self.kp.size
        self._ready = False
        self._sample = Sample.estimate_only(None)

    def reset(self, theta0=None) -> None:
        if theta0 is not None and np.size(theta0):
            raise ValueError(f"{self.name} has no parameters")
        self._sample = Sample.estimate_only(None)
        self._ready = True

    def _acceleration(self, x, xd, xd_dot) -> np.ndarray:
        """``q̈d − K_d ė − K_p e`` (n,)."""
        if not self._ready:
            raise RuntimeError(f"{type(self).__name__}: step() before reset()")
        n = self.n
        e, e_dot = x[:n] - xd[:n], x[n:] - xd[n:]
        return xd_dot[n:] - self.kd * e_dot - self.kp * e

    @property
    def sample(self) -> Sample:
        return self._sample

    @property
    def phi_hat(self):
        return self._sample.phi_hat

    @property
    def who(self) -> str:
        return self.name


class ComputedTorque(_SecondOrderShell):
    """``τ = M̂(q) (q̈d − K_d ė − K_p e) + ĥ(q, q̇)`` with the nominal model ``model``.

    Parameters
    ----------
    model : callable
        ``model(x) -> (M̂ (n, n), ĥ (n,))`` at ``x = [q; q̇]`` (2n,): the nominal inertia matrix and
        ``Ĉ q̇ + Ĝ + F̂ q̇``.  A plant input map ``τ = B⁻¹ v`` is the caller's to undo (hand in
        ``(B M̂, B ĥ)``), so that the applied torque is the law's.
    kp, kd : array_like, shape (n,)
        Diagonal gains, > 0.
    name : str
    """

    def __init__(self, model: Callable, kp, kd, name: str = "computed_torque"):
        super().__init__(name, kp, kd)
        self.model = model

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        a = self._acceleration(x, xd, xd_dot)
        m, h = self.model(x)
        self._sample = Sample.estimate_only(-np.linalg.solve(m, h))
        return m @ a + h


class PDFeedforward(_SecondOrderShell):
    """``v = q̈d − K_d ė − K_p e`` on ``[q; q̇]`` (the plant's input map makes it τ).

    Parameters
    ----------
    kp, kd : array_like, shape (n,)
        Diagonal gains, > 0.
    name : str
    """

    def __init__(self, kp, kd, name: str = "pd_ff"):
        super().__init__(name, kp, kd)
        self._zero = Sample.estimate_only(np.zeros(self.n))

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        v = self._acceleration(x, xd, xd_dot)
        self._sample = self._zero
        return v
