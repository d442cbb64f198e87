"""The Lb-DNN baseline (Patil et al. 2022; docs/method.md §4): a fully connected ``tanh`` network.

:class:`DNN` is an immutable description of the architecture (its widths);
it holds no parameters, every method takes ``theta`` explicitly, as
:class:`lbkan_fmu.KAN` does.  The hot path is in :mod:`lbkan_fmu.networks.dnn_kernels`;
:meth:`DNN.param_jacobian` states the closed form of the paper's baseline
literally (``∂(Vᵀφ)/∂vec(V) = I ⊗ φᵀ`` chained through
``Σ'_j = [diag(tanh'(·)); 0]``) in NumPy, which makes it an independent check
of the kernels as well as a public API.

Network and parameter layout (``L = len(widths) − 1`` weight matrices)::

    φ_0 = [x; 1],   φ_j = [tanh(V_{j−1}ᵀ φ_{j−1}); 1]  (j = 1 … L−1),   Φ̂ = V_{L−1}ᵀ φ_{L−1}
    V_j ∈ R^{(n_j + 1) × n_{j+1}},   θ = [vec(V_0); …; vec(V_{L−1})]   (vec stacks columns)

so entry ``(r, c)`` of ``V_j`` is ``θ[offset_j + c (n_j + 1) + r]`` and the
last row of each ``V_j`` holds the biases.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lbkan_fmu.networks.dnn_kernels import dnn_forward, dnn_vjp, dnn_work_size
from lbkan_fmu import jit
from lbkan_fmu.networks.base import KIND_DNN, KernelNetwork


@dataclass(frozen=True)
class DNN(KernelNetwork):
    """A fully connected ``tanh`` network ``[n_0, …, n_L]`` with bias-augmented layers.

    Parameters
    ----------
    widths : sequence of int
        Layer widths, input first; at least two entries.  Default: the
        paper's ``[4, 5, 5, 5, 4]``.
    """

    widths: tuple[int, ...] = (4, 5, 5, 5, 4)

    #: Network kind for the compiled step kernel; a DNN carries no recurrent state.
    kind: ClassVar[int] = KIND_DNN
    label: ClassVar[str] = "DNN"
    state_size: ClassVar[int] = 0

    def __post_init__(self):
        self._set_widths()

    # -- sizes and packing -------------------------------------------------
    @property
    def num_params(self) -> int:
        w = self.widths
        return sum((w[j] + 1) * w[j + 1] for j in range(self.n_layers))

    def layer_slices(self) -> list[slice]:
        """Slice of ``theta`` holding ``vec(V_j)`` for each layer."""
        out, start = [], 0
        for j in range(self.n_layers):
            size = (self.widths[j] + 1) * self.widths[j + 1]
            out.append(slice(start, start + size))
            start += size
        return out

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ip, fp)`` arrays for the compiled kernels (see :mod:`dnn_kernels`)."""
        return np.array([self.n_layers, *self.widths], dtype=np.int64), np.zeros(0)

    def work(self) -> np.ndarray:
        return np.zeros(jit.interpreted(dnn_work_size)(self.packed()[0]))   # no machine code to load for a size

    def layer_matrix(self, theta: np.ndarray, j: int) -> np.ndarray:
        """``V_j`` of shape ``(n_j + 1, n_{j+1})`` (a view of ``theta`` when possible)."""
        return np.asarray(theta)[self.layer_slices()[j]].reshape(self.widths[j] + 1, -1, order="F")

    # -- evaluation ----------------------------------------------------------
    def _kernels(self):
        return dnn_forward, dnn_vjp

    def param_jacobian(self, x, theta) -> np.ndarray:
        """``Φ̂' = ∂Φ̂/∂θ`` in closed form, shape ``(n_L, num_params)``.

        Block ``j`` is ``V_{L−1}ᵀ Σ'_{L−1} ⋯ V_{j+1}ᵀ Σ'_{j+1} (I_{n_{j+1}} ⊗ φ_jᵀ)``
        with ``Σ'_i = [diag(tanh'(V_{i−1}ᵀ φ_{i−1})); 0]`` of shape
        ``(n_i + 1, n_i)``; columns follow the ``vec`` (column-stacking) order.
        """
        x, theta = self._check(x, theta)
        phis, sigmas = [np.append(x, 1.0)], [None]
        for j in range(self.n_layers - 1):
            a = np.tanh(self.layer_matrix(theta, j).T @ phis[-1])
            phis.append(np.append(a, 1.0))
            sigmas.append(np.vstack([np.diag(1.0 - a**2), np.zeros((1, a.size))]))
        blocks = []
        left = np.eye(self.widths[-1])          # ∂Φ̂/∂z_{j+1}, z_{j+1} = V_jᵀ φ_j
        for j in range(self.n_layers - 1, -1, -1):
            blocks.append(left @ np.kron(np.eye(self.widths[j + 1]), phis[j][None, :]))
            if j > 0:
                left = left @ self.layer_matrix(theta, j).T @ sigmas[j]
        return np.hstack(blocks[::-1])
