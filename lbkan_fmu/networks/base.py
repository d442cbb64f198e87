"""What the feed-forward network descriptions (KAN, DNN) share: the initial draw and kernel-backed evaluation.

A description supplies ``widths`` (checked by ``_set_widths``; ``n_layers`` follows), ``num_params``, ``packed()``, ``work()``
and its two compiled kernels (``_kernels()``: forward and vector–Jacobian
product with the ABI of :mod:`lbkan_fmu.lyapunov`); this mixin turns them
into the checked public ``forward`` and ``vjp``.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError

# Network kinds (``network.kind``), which the step kernel (:mod:`lbkan_fmu.lyapunov`) dispatches on:
# defined in lbkan_fmu/networks/kinds.py, which the registry of controller kinds points at (re-exported).
from lbkan_fmu.networks.kinds import KIND_DNN, KIND_KAN, KIND_LSTM  # noqa: E402,F401


class KernelNetwork:
    """Mixin for frozen network descriptions; ``label`` names the network in messages."""

    label = "network"

    def _set_widths(self) -> tuple:
        """``widths`` as a tuple of ints, checked (at least two, all positive), set on the frozen description."""
        widths = tuple(int(w) for w in self.widths)
        if len(widths) < 2 or min(widths) < 1:
            raise ConfigError(f"{self.label} widths must be at least two positive integers, got {list(self.widths)}")
        object.__setattr__(self, "widths", widths)
        return widths

    @property
    def n_layers(self) -> int:
        """``L = len(widths) − 1``: weight matrices (DNN) or layers of edges (KAN)."""
        return len(self.widths) - 1

    def init_params(self, rng: np.random.Generator, low: float = -0.1, high: float = 0.1) -> np.ndarray:
        """``θ̂(0) ~ U(low, high)^num_params`` drawn from ``rng``."""
        return rng.uniform(low, high, size=self.num_params)

    def _check(self, x, theta):
        x = np.asarray(x, dtype=float)
        theta = np.asarray(theta, dtype=float)
        if x.shape != (self.widths[0],):
            raise ConfigError(f"{self.label} input must have shape ({self.widths[0]},), got {x.shape}")
        if theta.shape != (self.num_params,):
            raise ConfigError(f"{self.label} theta must have shape ({self.num_params},), got {theta.shape}")
        return x, theta

    def forward(self, x, theta) -> np.ndarray:
        """``Φ̂(x, θ)`` by the compiled kernel, shape ``(n_out,)``."""
        x, theta = self._check(x, theta)
        fwd, _ = self._kernels()
        ip, fp = self.packed()
        out = np.empty(self.widths[-1])
        fwd(x, theta, ip, fp, self.work(), out)
        return out

    def vjp(self, x, theta, e) -> np.ndarray:
        """``Φ̂'(x, θ)ᵀ e`` by reverse accumulation (no Jacobian formed), shape ``(num_params,)``."""
        x, theta = self._check(x, theta)
        fwd, vjp = self._kernels()
        ip, fp = self.packed()
        work = self.work()
        fwd(x, theta, ip, fp, work, np.empty(self.widths[-1]))
        g = np.empty(self.num_params)
        vjp(np.asarray(e, dtype=float), theta, ip, fp, work, g)
        return g
