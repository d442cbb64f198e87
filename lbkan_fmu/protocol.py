"""The controller contract and its conformance checker (in the spirit of Gymnasium's ``check_env``).

Contract:

1. ``name`` (str) and ``n`` (int, the state and input dimension) are fixed at
   construction.
2. ``reset()`` returns the controller to its initial condition: the initial
   parameters ``θ̂(0)`` it was built with (or the last ones passed to
   ``reset(theta0)``) and zero recurrent state.  It must be called before the
   first ``step``.
3. ``step(t, x, xd, xd_dot)`` takes the measured state, the desired state and
   its derivative at ``t`` (each shape ``(n,)``) and returns ``u``, shape
   ``(n,)``, the input to hold over the next communication step; it may
   update internal state (``θ̂``).  The returned array may be reused at the
   next call.  Stepping before ``reset`` raises ``RuntimeError``.
4. ``phi_hat`` is the controller's estimate ``Φ̂`` of the drift used at the
   last step (shape ``(n,)``), or ``None`` before the first step.
5. ``get_params()`` returns a copy of the current parameter vector (shape
   ``(p,)``, possibly empty); ``set_params(theta)`` replaces it (checkpoint
   restore, warm start) and raises ``ValueError`` on a wrong shape.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    name: str
    n: int

    def reset(self, theta0: np.ndarray | None = None) -> None: ...

    def step(self, t: float, x: np.ndarray, xd: np.ndarray, xd_dot: np.ndarray) -> np.ndarray: ...

    @property
    def phi_hat(self) -> np.ndarray | None: ...

    def get_params(self) -> np.ndarray: ...

    def set_params(self, theta: np.ndarray) -> None: ...


def check_controller(make, h: float = 1e-3, n_steps: int = 20) -> None:
    """Check that controllers from the factory ``make()`` meet the contract; raise ``AssertionError``.

    A factory is taken so that the "step before reset" rule can be checked on
    a fresh instance.
    """
    fresh = make()
    assert isinstance(fresh, Controller), f"{type(fresh).__name__} does not meet the Controller protocol"
    n = fresh.n
    assert isinstance(fresh.name, str) and fresh.name
    assert isinstance(n, int) and n > 0
    try:
        fresh.step(0.0, np.zeros(n), np.zeros(n), np.zeros(n))
    except RuntimeError:
        pass
    else:
        raise AssertionError("step before reset must raise RuntimeError")

    ctrl = make()
    rng = np.random.default_rng(0)
    xs = rng.uniform(-2, 2, size=(n_steps, n))

    def rollout():
        us = []
        for k in range(n_steps):
            t = k * h
            xd = np.sin(t + np.arange(n))
            xd_dot = np.cos(t + np.arange(n))
            u = ctrl.step(t, xs[k], xd, xd_dot)
            assert isinstance(u, np.ndarray) and u.shape == (n,), f"step returned {np.shape(u)}, expected {(n,)}"
            assert np.all(np.isfinite(u)), "step returned a non-finite input"
            assert ctrl.phi_hat is not None and np.shape(ctrl.phi_hat) == (n,)
            us.append(u.copy())
        return np.array(us)

    ctrl.reset()
    p0 = ctrl.get_params()
    assert isinstance(p0, np.ndarray) and p0.ndim == 1
    first = rollout()
    p1 = ctrl.get_params()
    assert p1 is not p0 and p1.shape == p0.shape
    ctrl.reset()
    assert np.array_equal(ctrl.get_params(), p0), "reset must restore the initial parameters"
    second = rollout()
    assert np.array_equal(first, second), "two rollouts after reset differ"
    # Checkpoint and restore: set_params(p1) then continuing equals the state after the rollout.
    ctrl.set_params(p1)
    assert np.array_equal(ctrl.get_params(), p1)
    returned = ctrl.get_params()
    returned += 1.0
    assert np.array_equal(ctrl.get_params(), p1), "get_params must return a copy"
    try:
        ctrl.set_params(np.zeros(p0.size + 1))
    except ValueError:
        pass
    else:
        raise AssertionError("set_params with a wrong shape must raise ValueError")
