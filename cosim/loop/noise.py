"""The generic loop's disturbance injection into an FMU and measurement noise (:func:`cosim.loop.master.simulate`).

Both call the kernels the compiled loops inline (:mod:`plants.disturbance`), so every loop
gives the same numbers.
"""

from __future__ import annotations

import numpy as np

from plants.disturbance import inject_at, measured_at


class Injection:
    """``u ↦ u + B⁻¹ d(t_k)``: the disturbance on an FMU's inputs, after the map and the limits.

    Parameters
    ----------
    dist : plants.disturbance.DisturbanceParams
    binv : ndarray, shape (n_u, n)
        ``B⁻¹`` of the input map (the identity without one).
    """

    def __init__(self, dist, binv):
        self.dist, self.binv = dist, np.ascontiguousarray(binv, dtype=float)
        self.d = np.zeros(self.binv.shape[1])
        self._out = np.zeros(self.binv.shape[0])

    def __call__(self, t: float, u) -> np.ndarray:
        inject_at(self.dist, self.binv, float(t), np.asarray(u, dtype=float), self.d, self._out)
        return self._out


class Measurement:
    """``x ↦ x + σ w_k``: white Gaussian noise on what the controller sees (step ``k``'s normals)."""

    def __init__(self, key, sigma):
        self.key, self.sigma = np.uint64(key), np.ascontiguousarray(sigma, dtype=float)
        self._out = np.zeros(self.sigma.size)

    def __call__(self, k: int, x) -> np.ndarray:
        measured_at(self.key, self.sigma, int(k), np.asarray(x, dtype=float), self._out)
        return self._out
