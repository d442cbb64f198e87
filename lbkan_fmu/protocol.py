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
4. ``sample`` is what the controller exposes after each step, a
   :class:`Sample`: its estimate ``Φ̂`` of the drift used at the last step
   (shape ``(n,)``, ``None`` before the first step), ``‖θ̂‖``, and the live
   parameter vector and node input ranges (no copy: the master hands the
   sample to the observers, which copy what they keep, e.g. only at
   snapshot steps).  Its ``theta`` equals ``get_params()``.
5. ``get_params()`` returns a copy of the current parameter vector (shape
   ``(p,)``, possibly empty); ``set_params(theta)`` replaces it (checkpoint
   restore, warm start) and raises ``ValueError`` on a wrong shape.
6. ``order`` (int, optional; read it with :func:`order_of`, absent means 1): the order of the plant
   the controller is designed for.  Order 1 is items 1-5 (``ẋ = f(x) + u``, one input per state).
   Order 2 (a mechanical plant ``q̈ = f(q, q̇) + B τ + d``, docs/method.md "Second-order plants"):
   ``n`` is still the number of inputs, ``step(t, x, xd, xd_dot)`` gets ``x = [q; q̇]``,
   ``xd = [qd; q̇d]`` and ``xd_dot = [q̇d; q̈d]`` (each shape ``(2n,)``, positions first) and returns
   ``τ``, shape ``(n,)``; ``sample.phi_hat`` estimates the lower half ``f`` of the drift, shape ``(n,)``.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


class Sample(NamedTuple):
    """What a controller exposes per step (contract item 4); arrays valid until its next step.

    ``phi_hat`` (n,) or None before the first step; ``theta_norm`` ``‖θ̂‖``
    after the step (0 without parameters); ``theta`` (p,) the current
    parameters; ``node_ranges`` (2, n_nodes) the running min and max of each
    network node's input (KAN; ``n_nodes = 0`` otherwise).
    """

    phi_hat: np.ndarray | None
    theta_norm: float
    theta: np.ndarray
    node_ranges: np.ndarray

    @classmethod
    def estimate_only(cls, phi_hat) -> "Sample":
        """The sample of a controller without parameters."""
        return cls(phi_hat, 0.0, _NO_PARAMS, _NO_RANGES)


_NO_PARAMS, _NO_RANGES = np.empty(0), np.empty((2, 0))


def order_of(controller) -> int:
    """The plant order ``controller`` is designed for (contract item 6): its ``order``, 1 when it has none."""
    return int(getattr(controller, "order", 1))


@runtime_checkable
class Controller(Protocol):
    name: str
    n: int

    def reset(self, theta0: np.ndarray | None = None) -> None: ...

    def step(self, t: float, x: np.ndarray, xd: np.ndarray, xd_dot: np.ndarray) -> np.ndarray: ...

    @property
    def sample(self) -> Sample: ...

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
    assert order_of(fresh) in (1, 2), f"order must be 1 or 2, got {order_of(fresh)}"
    m = order_of(fresh) * n         # the length of x, xd and xd_dot (item 6)
    try:
        fresh.step(0.0, np.zeros(m), np.zeros(m), np.zeros(m))
    except RuntimeError:
        pass
    else:
        raise AssertionError("step before reset must raise RuntimeError")

    ctrl = make()
    rng = np.random.default_rng(0)
    xs = rng.uniform(-2, 2, size=(n_steps, m))

    def rollout():
        us = []
        for k in range(n_steps):
            t = k * h
            xd = np.sin(t + np.arange(m))
            xd_dot = np.cos(t + np.arange(m))
            u = ctrl.step(t, xs[k], xd, xd_dot)
            assert isinstance(u, np.ndarray) and u.shape == (n,), f"step returned {np.shape(u)}, expected {(n,)}"
            assert np.all(np.isfinite(u)), "step returned a non-finite input"
            s = ctrl.sample
            assert isinstance(s, Sample), f"sample is {type(s).__name__}, expected lbkan_fmu.protocol.Sample"
            assert s.phi_hat is not None and np.shape(s.phi_hat) == (n,)
            assert np.array_equal(s.theta, ctrl.get_params()), "sample.theta must be the current parameters"
            assert abs(s.theta_norm - np.linalg.norm(s.theta)) <= 1e-12 * (1 + s.theta_norm), "sample.theta_norm != ‖θ̂‖"
            assert np.ndim(s.node_ranges) == 2 and np.shape(s.node_ranges)[0] == 2
            us.append(u.copy())
        return np.array(us)

    ctrl.reset()
    assert ctrl.sample.phi_hat is None, "sample.phi_hat must be None before the first step"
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
