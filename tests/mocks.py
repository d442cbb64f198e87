"""Small plants and controllers with known answers, for the master and conformance tests."""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import PlantTerminated
from lbkan_fmu.law import control_law
from lbkan_fmu.protocol import Sample


class IntegratorPlant:
    """``ẋ = u``, stepped exactly (u held): ``x_{k+1} = x_k + h u_k``.

    ``end_at`` makes the plant end the run (PlantTerminated) at that step;
    ``nan_at`` makes it return NaN from that step on.
    """

    def __init__(self, n=2, end_at=None, nan_at=None):
        self.input_names = tuple(f"u{i}" for i in range(n))
        self.output_names = tuple(f"x{i}" for i in range(n))
        self.n = n
        self.end_at, self.nan_at = end_at, nan_at
        self._x = np.zeros(n)
        self._k = 0
        self._live = False

    def reset(self, x0=None):
        self._x[:] = 0.0 if x0 is None else x0
        self._k = 0
        self._live = True
        return self._x.copy()

    def step(self, t, h, u):
        if not self._live:
            raise RuntimeError("step before reset or after close")
        if self.end_at is not None and self._k == self.end_at:
            raise PlantTerminated(t, "mock end")
        self._x += h * u
        self._k += 1
        if self.nan_at is not None and self._k >= self.nan_at:
            self._x[:] = np.nan
        return self._x

    def drift(self, y):
        return np.zeros(self.n)

    def close(self):
        self._live = False


class ConstantController:
    """``u = c``; no parameters."""

    name = "constant"

    def __init__(self, n=2, c=1.0):
        self.n = n
        self._u = np.full(n, c)
        self._ready = False
        self.phi_hat = None

    def reset(self, theta0=None):
        self._ready = True
        self.phi_hat = None

    def step(self, t, x, xd, xd_dot):
        if not self._ready:
            raise RuntimeError("step before reset")
        self.phi_hat = np.zeros(self.n)
        return self._u

    @property
    def sample(self):
        return Sample.estimate_only(self.phi_hat)

    def get_params(self):
        return np.zeros(0)

    def set_params(self, theta):
        if np.shape(theta) != (0,):
            raise ValueError("no parameters")


class OracleController(ConstantController):
    """The control law with ``Φ̂ = f`` exactly (the true drift of ``plant``).

    With ``k_s = 0`` and no disturbance, the closed loop is ``ė = −k_e e``.
    """

    name = "oracle"

    def __init__(self, plant, k_e=11.0, k_s=0.0):
        super().__init__(len(plant.output_names))
        self.plant, self.k_e, self.k_s = plant, k_e, k_s

    def step(self, t, x, xd, xd_dot):
        if not self._ready:
            raise RuntimeError("step before reset")
        self.phi_hat = self.plant.drift(x)
        control_law(self.phi_hat, x - xd, xd_dot, self.k_e, self.k_s, self._u)
        return self._u


class NegX(ConstantController):
    """The trivial controller ``u = -x``, ``Φ̂ = 0``, no parameters (the FMU-plant tests and bench_fmu)."""

    name = "neg"

    def __init__(self, n=4):
        super().__init__(n, 0.0)

    def reset(self, theta0=None):
        super().reset(theta0)
        self.phi_hat = np.zeros(self.n)

    def step(self, t, x, xd, xd_dot):
        return np.negative(x, out=self._u)


class TrajectoryObserver:
    """Keeps every sample (t, x, u) and how the run finished."""

    def __init__(self):
        self.t, self.x, self.u = [], [], []
        self.finished = None

    def observe(self, k, t, x, xd, u, sample):
        self.t.append(t)
        self.x.append(np.array(x, copy=True))
        self.u.append(np.array(u, copy=True))

    def finish(self, steps, status):
        self.finished = (steps, status)
