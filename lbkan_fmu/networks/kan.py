"""The Kolmogorov–Arnold network of the paper (docs/method.md §2).

:class:`KAN` is an immutable description of an architecture: widths, grid,
spline degree and per-layer grid ranges.  It holds no parameters; every method
takes ``theta`` explicitly, so the same object serves the controller, the
tests and the Monte Carlo search.  The hot path (forward pass and ``Φ̂'ᵀ e``)
is in :mod:`lbkan_fmu.networks.kan_kernels`; the dense Jacobians here follow the
paper's closed form (``Λ_l = X_lᵀ ⊗ I``, ``Ξ_l = θ̂_l X'_l``) literally, which
makes them an independent check of the kernels as well as a public API.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lbkan_fmu.networks.bspline import basis
from lbkan_fmu import jit
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.base import KIND_KAN, KernelNetwork
from lbkan_fmu.networks.kan_backprop import kan_vjp
from lbkan_fmu.networks.kan_kernels import kan_forward, kan_work_size, silu

#: Default grid range of the first layer: it must cover x(0) ~ U(-8, 8) (docs/method.md §6).
FIRST_LAYER_RANGE = (-8.0, 8.0)
#: Default grid range of hidden layers; their inputs are sums of small edge functions.
HIDDEN_LAYER_RANGE = (-2.0, 2.0)


@dataclass(frozen=True)
class KAN(KernelNetwork):
    """A KAN architecture ``[n_1, …, n_{L+1}]`` with B-spline edges.

    Parameters
    ----------
    widths : sequence of int
        Layer widths, input first; at least two entries.
    grid_size : int
        ``G``, number of grid intervals per layer.
    spline_order : int
        ``k``, the B-spline degree (pykan calls it the order).
    grid_ranges : sequence of (float, float), optional
        ``[a_l, b_l]`` for each of the ``L`` layers.  Default: ±8 on the first
        layer, ±2 on the others.
    """

    widths: tuple[int, ...]
    grid_size: int = 5
    spline_order: int = 3
    grid_ranges: tuple[tuple[float, float], ...] | None = None

    #: Network kind for the compiled step kernel; a KAN carries no recurrent state.
    kind: ClassVar[int] = KIND_KAN
    label: ClassVar[str] = "KAN"
    state_size: ClassVar[int] = 0

    def __post_init__(self):
        widths = self._set_widths()
        if self.grid_size < 1 or self.spline_order < 0:
            raise ConfigError("KAN grid_size must be >= 1 and spline_order >= 0")
        L = len(widths) - 1
        ranges = self.grid_ranges
        if ranges is None:
            ranges = (FIRST_LAYER_RANGE,) + (HIDDEN_LAYER_RANGE,) * (L - 1)
        ranges = tuple((float(a), float(b)) for a, b in ranges)
        if len(ranges) != L:
            raise ConfigError(f"KAN grid_ranges needs one [low, high] per layer ({L}), got {len(ranges)}")
        for a, b in ranges:
            if not (np.isfinite(a) and np.isfinite(b) and a < b):
                raise ConfigError(f"KAN grid range [{a}, {b}] must be finite with low < high")
        object.__setattr__(self, "grid_ranges", ranges)

    # -- sizes and packing -------------------------------------------------
    @property
    def n_basis(self) -> int:
        """``M = G + k`` B-splines per edge."""
        return self.grid_size + self.spline_order

    @property
    def n_nodes(self) -> int:
        """Number of edge-input nodes, ``Σ_{l≤L} n_l`` (the rows of ``node_ranges``)."""
        return sum(self.widths[:-1])

    @property
    def num_params(self) -> int:
        w = self.widths
        return sum(w[l] * w[l + 1] for l in range(self.n_layers)) * (self.n_basis + 1)

    def layer_slices(self) -> list[slice]:
        """Slice of ``theta`` holding ``vec(θ_l)`` for each layer."""
        out, start = [], 0
        for l in range(self.n_layers):
            size = self.widths[l] * self.widths[l + 1] * (self.n_basis + 1)
            out.append(slice(start, start + size))
            start += size
        return out

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ip, fp)`` arrays for the compiled kernels (see :mod:`kan_kernels`)."""
        ip = np.array([self.n_layers, self.grid_size, self.spline_order, *self.widths], dtype=np.int64)
        fp = np.array([v for a, b in self.grid_ranges for v in (a, (b - a) / self.grid_size)])
        return ip, fp

    def work(self) -> np.ndarray:
        return np.zeros(jit.interpreted(kan_work_size)(self.packed()[0]))   # no machine code to load for a size

    def layer_matrix(self, theta: np.ndarray, l: int) -> np.ndarray:
        """``θ_l`` as the matrix of shape ``(n_{l+1}, n_l (M+1))``."""
        n_out = self.widths[l + 1]
        return np.asarray(theta)[self.layer_slices()[l]].reshape(n_out, -1, order="F")

    # -- evaluation ----------------------------------------------------------
    def _kernels(self):
        return kan_forward, kan_vjp

    def features(self, eta: np.ndarray, l: int) -> tuple[np.ndarray, np.ndarray]:
        """Layer ``l``'s feature vector ``X_l`` and its derivative blocks.

        Returns
        -------
        X : ndarray, shape (n_l (M+1),)
            ``[X_{l,1}; …; X_{l,n_l}]`` with ``X_{l,i} = [b(η_i), B_1(η_i), …, B_M(η_i)]``.
        dX : ndarray, shape (n_l, M+1)
            ``dX[i] = ∂X_{l,i}/∂η_i`` (the diagonal blocks of ``X'_l``).
        """
        a, b = self.grid_ranges[l]
        B, dB = basis(eta, a, b, self.grid_size, self.spline_order)
        s, ds = np.empty(len(eta)), np.empty(len(eta))
        for i, v in enumerate(eta):
            s[i], ds[i] = silu(float(v))
        X = np.hstack([s[:, None], B])
        dX = np.hstack([ds[:, None], dB])
        return X.ravel(), dX

    def _layers(self, x, theta):
        """Forward pass in the paper's matrix form: per layer ``(X_l, Ξ_l)``."""
        eta = np.asarray(x, dtype=float)
        out = []
        for l in range(self.n_layers):
            X, dX = self.features(eta, l)
            th = self.layer_matrix(theta, l)
            n_in, m1 = dX.shape
            Xp = np.zeros((n_in * m1, n_in))            # X'_l, block diagonal
            for i in range(n_in):
                Xp[i * m1:(i + 1) * m1, i] = dX[i]
            out.append((X, th @ Xp))
            eta = th @ X
        return out, eta

    def input_jacobian(self, x, theta) -> np.ndarray:
        """``∂Φ̂/∂x = Ξ_L ⋯ Ξ_1``, shape ``(n_{L+1}, n_1)``."""
        x, theta = self._check(x, theta)
        layers, _ = self._layers(x, theta)
        J = np.eye(self.widths[0])
        for _, xi in layers:
            J = xi @ J
        return J

    def param_jacobian(self, x, theta) -> np.ndarray:
        """``Φ̂' = [Ψ̂'_1, …, Ψ̂'_L]`` in closed form, shape ``(n_{L+1}, num_params)``.

        ``Ψ̂'_l = (Ξ_L ⋯ Ξ_{l+1}) Λ_l`` with ``Λ_l = X_lᵀ ⊗ I_{n_{l+1}}`` (paper
        Eq. jacobian); columns follow the ``vec`` (column-stacking) order.
        """
        x, theta = self._check(x, theta)
        layers, _ = self._layers(x, theta)
        blocks = []
        left = np.eye(self.widths[-1])
        for l in range(self.n_layers - 1, -1, -1):
            X, xi = layers[l]
            lam = np.kron(X[None, :], np.eye(self.widths[l + 1]))
            blocks.append(left @ lam)
            left = left @ xi
        return np.hstack(blocks[::-1])

    def edge_function(self, theta, l: int, j: int, i: int, eta) -> np.ndarray:
        """``φ_{l,j,i}(η) = θ_{l,j,i} · X(η)`` at the points ``eta``, shape ``(p,)``."""
        eta = np.atleast_1d(np.asarray(eta, dtype=float))
        a, b = self.grid_ranges[l]
        B, _ = basis(eta, a, b, self.grid_size, self.spline_order)
        s = eta / (1.0 + np.exp(-eta))
        m1 = self.n_basis + 1
        row = self.layer_matrix(theta, l)[j, i * m1:(i + 1) * m1]
        return row[0] * s + B @ row[1:]
