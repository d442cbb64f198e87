"""The Lb-LSTM baseline (Griffis et al. 2023; docs/method.md §4): one LSTM cell with a linear read-out.

:class:`LSTM` is an immutable description (state dimension and units); it
holds neither parameters nor recurrent state, every method takes ``theta``
and ``state`` explicitly.  The hot path is in :mod:`lbkan_fmu.networks.lstm_kernels`;
:meth:`LSTM.param_jacobian` is the dense closed form in NumPy, an independent
check of the kernels.

Cell, with ``ζ = [x; ĥ; 1]`` (``m = n + U + 1``) and ``(ĥ, ĉ)`` carried from
the previous control step::

    f, i, o = σ(W_fᵀ ζ), σ(W_iᵀ ζ), σ(W_oᵀ ζ)      (σ the logistic sigmoid)
    c* = tanh(W_cᵀ ζ),  c = f ⊙ ĉ + i ⊙ c*,  h = o ⊙ tanh(c),  Φ̂ = W_hᵀ [h; 1]

Parameter layout, ``vec`` stacking columns::

    θ = [vec(W_f); vec(W_i); vec(W_o); vec(W_c); vec(W_h)]
    W_f, W_i, W_o, W_c ∈ R^{m × U},   W_h ∈ R^{(U + 1) × n}

(the last row of each matrix holds the biases), ``4 m U + (U + 1) n``
parameters.  Recurrent state layout: ``state = [h; c]``, length ``2U``, zero
at reset.  The Jacobian is taken with ``ĥ, ĉ`` fixed (no back-propagation
through time), as in the paper's baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lbkan_fmu import jit
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.networks.base import KIND_LSTM
from lbkan_fmu.networks.lstm_kernels import lstm_commit, lstm_forward, lstm_vjp, lstm_work_size

#: Order of the gate matrices in θ.
GATES = ("f", "i", "o", "c")


@dataclass(frozen=True)
class LSTM:
    """One LSTM cell of ``units`` units on an ``n``-dimensional state, output width ``n``.

    Parameters
    ----------
    n : int
        Input width (the plant's state dimension, or len(ζ) of the second-order law).
    units : int
        ``U``, the size of the hidden and cell states (paper: 5).
    n_out : int
        Output width (0: ``n``, the first-order law's).
    """

    n: int = 4
    units: int = 5
    n_out: int = 0

    kind: ClassVar[int] = KIND_LSTM

    def __post_init__(self):
        if int(self.n) < 1 or int(self.units) < 1:
            raise ConfigError(f"LSTM n and units must be positive integers, got n={self.n}, units={self.units}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "units", int(self.units))
        object.__setattr__(self, "n_out", int(self.n_out) or self.n)
        if self.n_out < 1:
            raise ConfigError(f"LSTM n_out must be a positive integer, got {self.n_out}")

    # -- sizes and packing -------------------------------------------------
    @property
    def widths(self) -> tuple[int, int]:
        return (self.n, self.n_out)

    @property
    def state_size(self) -> int:
        return 2 * self.units

    @property
    def m(self) -> int:
        """Length of the cell input ``ζ = [x; ĥ; 1]``."""
        return self.n + self.units + 1

    @property
    def num_params(self) -> int:
        return 4 * self.m * self.units + (self.units + 1) * self.n_out

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ip, fp)`` arrays for the compiled kernels (see :mod:`lstm_kernels`)."""
        sizes = [self.n, self.units] if self.n_out == self.n else [self.n, self.units, self.n_out]
        return np.array(sizes, dtype=np.int64), np.zeros(0)

    def work(self) -> np.ndarray:
        return np.zeros(jit.interpreted(lstm_work_size)(self.packed()[0]))   # no machine code to load for a size

    def matrices(self, theta) -> dict[str, np.ndarray]:
        """``{"f", "i", "o", "c"}`` of shape ``(m, U)`` and ``"h"`` of shape ``(U + 1, n_out)``."""
        theta = np.asarray(theta)
        gs = self.m * self.units
        out = {q: theta[k * gs:(k + 1) * gs].reshape(self.m, self.units, order="F") for k, q in enumerate(GATES)}
        out["h"] = theta[4 * gs:].reshape(self.units + 1, self.n_out, order="F")
        return out

    # -- evaluation ----------------------------------------------------------
    def init_params(self, rng: np.random.Generator, low: float = -0.1, high: float = 0.1) -> np.ndarray:
        """``θ̂(0) ~ U(low, high)^num_params`` drawn from ``rng``."""
        return rng.uniform(low, high, size=self.num_params)

    def _check(self, x, theta, state):
        x = np.asarray(x, dtype=float)
        theta = np.asarray(theta, dtype=float)
        state = np.zeros(self.state_size) if state is None else np.asarray(state, dtype=float)
        if x.shape != (self.n,):
            raise ConfigError(f"LSTM input must have shape ({self.n},), got {x.shape}")
        if theta.shape != (self.num_params,):
            raise ConfigError(f"LSTM theta must have shape ({self.num_params},), got {theta.shape}")
        if state.shape != (self.state_size,):
            raise ConfigError(f"LSTM state must have shape ({self.state_size},), got {state.shape}")
        return x, theta, state

    def _run(self, x, theta, state):
        x, theta, state = self._check(x, theta, state)
        ip, fp = self.packed()
        work = self.work()
        out = np.empty(self.n_out)
        lstm_forward(x, theta, state, ip, fp, work, out)
        return out, work, theta, state

    def forward(self, x, theta, state=None) -> np.ndarray:
        """``Φ̂(x, θ; ĥ, ĉ)`` by the compiled kernel, shape ``(n,)``; ``state = [ĥ; ĉ]`` (default zeros)."""
        return self._run(x, theta, state)[0]

    def next_state(self, x, theta, state=None) -> np.ndarray:
        """The cell's new ``[h; c]``, shape ``(2U,)``: the ``state`` of the next step."""
        _, work, _, _ = self._run(x, theta, state)
        new = np.zeros(self.state_size)
        lstm_commit(new, work)
        return new

    def vjp(self, x, theta, e, state=None) -> np.ndarray:
        """``Φ̂'ᵀ e`` (``ĥ, ĉ`` fixed) without forming the Jacobian, shape ``(num_params,)``."""
        _, work, theta, state = self._run(x, theta, state)
        ip, fp = self.packed()
        g = np.empty(self.num_params)
        lstm_vjp(np.asarray(e, dtype=float), theta, state, ip, fp, work, g)
        return g

    def param_jacobian(self, x, theta, state=None) -> np.ndarray:
        """``Φ̂' = ∂Φ̂/∂θ`` with ``ĥ, ĉ`` fixed, dense, shape ``(n, num_params)``.

        ``∂Φ̂/∂vec(W_q) = W_h[:U]ᵀ diag(∂h/∂z_q) (I_U ⊗ ζᵀ)`` for each gate
        (``z_q = W_qᵀ ζ``) and ``∂Φ̂/∂vec(W_h) = I_n ⊗ [h; 1]ᵀ``.
        """
        x, theta, state = self._check(x, theta, state)
        U = self.units
        W = self.matrices(theta)
        h_prev, c_prev = state[:U], state[U:]
        zeta = np.concatenate([x, h_prev, [1.0]])
        sig = lambda z: 1.0 / (1.0 + np.exp(-z))
        f, i, o = (sig(W[q].T @ zeta) for q in "fio")
        cs = np.tanh(W["c"].T @ zeta)
        c = f * c_prev + i * cs
        tc = np.tanh(c)
        h = o * tc
        dh_dc = o * (1.0 - tc**2)
        dh_dz = {"f": dh_dc * c_prev * f * (1 - f), "i": dh_dc * cs * i * (1 - i),
                 "o": tc * o * (1 - o), "c": dh_dc * i * (1 - cs**2)}
        lam = np.kron(np.eye(U), zeta[None, :])         # ∂z_q/∂vec(W_q), (U, m U)
        blocks = [W["h"][:U].T @ np.diag(dh_dz[q]) @ lam for q in GATES]
        blocks.append(np.kron(np.eye(self.n_out), np.append(h, 1.0)[None, :]))
        return np.hstack(blocks)
