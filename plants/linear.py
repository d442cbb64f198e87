"""A built-in linear plant ``ẋ = A x + B u + d(t)`` behind the :class:`plants.Plant` contract.

For users who have a state-space model and for the checks of the linear
rivals against python-control: the dynamics are exactly linear, so one RK4
step of ``ẋ = A x`` is the degree-4 Taylor polynomial of ``exp(A h)``.

``d(t)`` is the paper's ``d_amp cos(d_freq t)`` on every component, as for
:class:`plants.FourStatePlant`.  The input is held over each step;
``integrator`` is ``"euler"`` or ``"rk4"`` (the project's one RK4,
:func:`plants.rk4.rk4_stepper`, ``d`` evaluated at the stage times) with
``n_substeps`` equal substeps per communication step, substep times
``t + s·hs`` from the substep index.  The drift the metrics see is
``f(x) = A x``; the controller's input map defaults to ``u = B⁻¹ v``
(:class:`cosim.config.plant.PlantConfig`), so the controller sees
``ẋ = A x + v + d`` as every controller is designed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.jit import inline_kernel, kernel
from plants.rk4 import euler_update, rk4_stepper

EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}


class LinearParams(NamedTuple):
    """The linear plant's numbers for a compiled step: ``a`` (n, n), ``b`` (n, n), the disturbance, the solver."""

    a: np.ndarray
    b: np.ndarray
    d_amp: float
    d_freq: float
    integrator: int
    n_sub: int


@inline_kernel
def linear_drift(a, x, out):
    """``out = A x`` (shape (n,)), each row summed left to right."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += a[i, j] * x[j]
        out[i] = acc


@inline_kernel
def _slope(f, bu, d, k):
    """``k = (A x + B u) + d``; ``f`` holds ``A x`` (``k`` may be ``f``)."""
    for i in range(k.shape[0]):
        k[i] = f[i] + bu[i] + d


@inline_kernel
def _stage_slope(ctx, j, t, xs, k):
    """The derivative of the RK4 step: ``k = (A xs + B u) + d(t)``; ``ctx = (bu, lp)``."""
    bu, lp = ctx
    linear_drift(lp.a, xs, k)
    _slope(k, bu, lp.d_amp * np.cos(lp.d_freq * t), k)
    return 0


_rk4_step = rk4_stepper(_stage_slope)


@kernel
def linear_advance(t, h, x, u, lp, work):
    """Advance ``x`` (n,) in place from ``t`` to ``t + h`` with ``u`` (n,) held.

    ``work`` (6, n) scratch: ``B u`` (constant over the step), then ``k1``-``k4`` and the stage point.
    """
    bu, k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4], work[5]
    linear_drift(lp.b, u, bu)
    hs = h / lp.n_sub
    for s in range(lp.n_sub):
        ts = t + s * hs
        linear_drift(lp.a, x, k1)
        _slope(k1, bu, lp.d_amp * np.cos(lp.d_freq * ts), k1)
        if lp.integrator == EULER:
            euler_update(x, hs, k1)
        else:
            _rk4_step((bu, lp), ts, hs, x, xs, k1, k2, k3, k4)


def _matrix(m, name: str, n: int | None = None) -> np.ndarray:
    """``m`` as a finite square float matrix (of size ``n`` when given); ConfigError naming ``name``."""
    m = np.array(m, dtype=float, copy=True)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
        raise ConfigError(f"linear plant {name}: expected a square matrix, got shape {m.shape}")
    if n is not None and m.shape[0] != n:
        raise ConfigError(f"linear plant {name}: expected {n}x{n} (the size of a), got {m.shape[0]}x{m.shape[1]}")
    if not np.all(np.isfinite(m)):
        raise ConfigError(f"linear plant {name}: expected finite numbers")
    return m


class LinearPlant:
    """``ẋ = A x + B u + d(t)``, ``d(t) = d_amp cos(d_freq t)`` on every component.

    Parameters
    ----------
    a : array_like, shape (n, n)
    b : array_like, shape (n, n)
        Invertible (the controllers are fully actuated).
    x0 : array_like, shape (n,), optional
        Default initial state for ``reset()`` (zeros).
    integrator : {"euler", "rk4"}
    n_substeps : int
    d_amp, d_freq : float
    """

    def __init__(self, a, b, x0=None, integrator: str = "rk4", n_substeps: int = 1, d_amp: float = 0.1,
                 d_freq: float = 0.5):
        if integrator not in INTEGRATORS:
            raise ConfigError(f"plant integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
        if int(n_substeps) < 1:
            raise ConfigError(f"plant n_substeps must be >= 1, got {n_substeps}")
        self.a = _matrix(a, "a")
        n = self.a.shape[0]
        self.b = _matrix(b, "b", n)
        if np.linalg.cond(self.b) > 1e12:
            raise ConfigError("linear plant b: expected an invertible matrix (u = B⁻¹ v), got a singular one")
        self.input_names = tuple(f"u{i + 1}" for i in range(n))
        self.output_names = tuple(f"x{i + 1}" for i in range(n))
        self.x0 = self._state(np.zeros(n) if x0 is None else x0)
        self.integrator = integrator
        self.n_substeps = int(n_substeps)
        self.d_amp, self.d_freq = float(d_amp), float(d_freq)
        self.params = LinearParams(self.a, self.b, self.d_amp, self.d_freq, INTEGRATORS[integrator],
                                   self.n_substeps)
        self._x = np.zeros(n)
        self._work = np.zeros((6, n))
        self._live = False
        self._closed = False

    def _state(self, x0) -> np.ndarray:
        x0 = np.array(x0, dtype=float, copy=True)
        n = self.a.shape[0]
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"linear plant x0 must be {n} finite numbers, got {np.ravel(x0).tolist()}")
        return x0

    def reset(self, x0=None) -> np.ndarray:
        if self._closed:
            raise RuntimeError("LinearPlant: reset() after close()")
        self._x[:] = self.x0 if x0 is None else self._state(x0)
        self._live = True
        return self._x.copy()

    def step(self, t: float, h: float, u) -> np.ndarray:
        if not self._live:
            raise RuntimeError("LinearPlant: step() before reset() or after close()")
        linear_advance(float(t), float(h), self._x, np.asarray(u, dtype=float), self.params, self._work)
        return self._x

    def set_x(self, x) -> None:
        """Overwrite the current state (after a compiled loop advanced a copy of it)."""
        self._x[:] = x

    def drift(self, y) -> np.ndarray:
        return self.a @ np.asarray(y, dtype=float)

    def close(self) -> None:
        self._live = False
        self._closed = True
