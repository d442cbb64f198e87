"""A built-in linear plant ``ẋ = A x + B u + d(t)`` behind the :class:`plants.Plant` contract.

For users who have a state-space model and for the checks of the linear
rivals against python-control: the dynamics are exactly linear, so one RK4
step of ``ẋ = A x`` is the degree-4 Taylor polynomial of ``exp(A h)``.

``d(t)`` is the paper's ``d_amp cos(d_freq t)`` on every component, as for
:class:`plants.FourStatePlant`, or any kind of :mod:`plants.disturbance`.  The input is held over each step;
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
from plants.builtin import EULER, INTEGRATORS, RK4, BuiltinPlant, integrator_code  # noqa: F401
from plants.disturbance import DisturbanceParams, disturbance_into, paper
from plants.rk4 import euler_update, rk4_stepper



class LinearParams(NamedTuple):
    """The linear plant's numbers for a compiled step: ``a`` (n, n), ``b`` (n, n), the disturbance, the solver."""

    a: np.ndarray
    b: np.ndarray
    dist: DisturbanceParams
    integrator: int
    n_sub: int


@inline_kernel
def linear_drift(a, x, out):
    """``out = A x`` (``a`` (m, n), ``x`` (n,), ``out`` (m,)), each row summed left to right."""
    n = x.shape[0]
    for i in range(out.shape[0]):
        acc = 0.0
        for j in range(n):
            acc += a[i, j] * x[j]
        out[i] = acc


@inline_kernel
def _slope(f, bu, d, k):
    """``k = (A x + B u) + d``; ``f`` holds ``A x``, ``d`` = d(t) (``k`` may be ``f``)."""
    for i in range(k.shape[0]):
        k[i] = f[i] + bu[i] + d[i]


@inline_kernel
def _stage_slope(ctx, j, t, xs, k):
    """The derivative of the RK4 step: ``k = (A xs + B u) + d(t)``; ``ctx = (bu, lp, d)``."""
    bu, lp, d = ctx
    linear_drift(lp.a, xs, k)
    if j != 2:      # k3's time is k2's
        disturbance_into(lp.dist, t, d)
    _slope(k, bu, d, k)
    return 0


_rk4_step = rk4_stepper(_stage_slope)


@kernel
def linear_advance(t, h, x, u, lp, work):
    """Advance ``x`` (n,) in place from ``t`` to ``t + h`` with ``u`` (n,) held.

    ``work`` (7, n) scratch: ``B u`` (constant over the step), ``k1``-``k4``, the stage point, ``d``.
    """
    bu, k1, k2, k3, k4, xs, d = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    linear_drift(lp.b, u, bu)
    hs = h / lp.n_sub
    for s in range(lp.n_sub):
        ts = t + s * hs
        linear_drift(lp.a, x, k1)
        disturbance_into(lp.dist, ts, d)
        _slope(k1, bu, d, k1)
        if lp.integrator == EULER:
            euler_update(x, hs, k1)
        else:
            _rk4_step((bu, lp, d), ts, hs, x, xs, k1, k2, k3, k4)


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


class LinearPlant(BuiltinPlant):
    """``ẋ = A x + B u + d(t)``, ``d(t) = d_amp cos(d_freq t)`` on every component unless ``disturbance``.

    Parameters
    ----------
    a : array_like, shape (n, n)
    b : array_like, shape (n, n) or (n, n/2)
        Invertible (the controllers are fully actuated); or, for a second-order plant
        ``x = [q; q̇]`` (``[plant] order = 2``), n/2 columns whose lower block is invertible.
    x0 : array_like, shape (n,), optional
        Default initial state for ``reset()`` (zeros).
    integrator : {"euler", "rk4"}
    n_substeps : int
    d_amp, d_freq : float
    disturbance : plants.disturbance.DisturbanceParams, optional
        Any other disturbance (n channels); ``d_amp``, ``d_freq`` are then unused.
    """

    label = "linear plant"

    def __init__(self, a, b, x0=None, integrator: str = "rk4", n_substeps: int = 1, d_amp: float = 0.1,
                 d_freq: float = 0.5, disturbance: DisturbanceParams | None = None):
        code, self.n_substeps = integrator_code(integrator, n_substeps)
        self.a = _matrix(a, "a")
        n = self.n = self.a.shape[0]
        b = np.array(b, dtype=float)
        self.b = _matrix(b, "b", n) if b.ndim != 2 or b.shape[1] != n // 2 or n % 2 else b
        m = self.b.shape[1]
        if not np.all(np.isfinite(self.b)):
            raise ConfigError("linear plant b: expected finite numbers")
        if np.linalg.cond(self.b[n - m:]) > 1e12:
            raise ConfigError("linear plant b: expected an invertible matrix (u = B⁻¹ v), got a singular one")
        self.input_names = tuple(f"u{i + 1}" for i in range(m))
        self.output_names = tuple(f"x{i + 1}" for i in range(n))
        self.integrator = integrator
        self.d_amp, self.d_freq = float(d_amp), float(d_freq)
        self.disturbance = paper(n, self.d_amp, self.d_freq) if disturbance is None else disturbance
        if m < n:       # second order: d acts on q̈ only (the first rows are q̇ = the velocities)
            d = self.disturbance
            top = lambda v: np.concatenate([np.zeros(n - m), np.asarray(v, dtype=float)[n - m:]])
            self.disturbance = d._replace(level=top(d.level), amp=top(d.amp), std=top(d.std))
        self.params = LinearParams(self.a, self.b, self.disturbance, code, self.n_substeps)
        self._work = np.zeros((7, n))
        self._start(np.zeros(n) if x0 is None else x0)

    def advance(self, t: float, h: float, u) -> None:
        linear_advance(float(t), float(h), self._x, np.asarray(u, dtype=float), self.params, self._work)

    def drift(self, y) -> np.ndarray:
        return self.a @ np.asarray(y, dtype=float)
