"""The input map and the actuator limits between a controller's ``v`` and the input a plant receives.

Every controller is designed in the measured state ``x`` and produces ``v``,
the input of ``ẋ = f(x) + v + d``.  A real plant takes ``u`` with
``ẋ = f(x) + B u + d``; the map applies ``v`` as

- ``u = B⁻¹ v + o`` (``MAP_FULL``: a known, invertible ``B``), or
- ``u_i = s_i v_i + o_i`` (``MAP_DIAG``: per channel, ``s_i = 1 / B_ii``), or
- ``u = v`` (``MAP_NONE``),

then clips ``u`` to ``[u_min, u_max]`` channel by channel.  A channel is
*clipped* when the mapped value lay outside its limits (a NaN is not clipped:
the master's divergence check sees it).  While a channel is clipped the
Lyapunov-based update (:func:`lbkan_fmu.lyapunov.lb_step_actuated`) leaves it
out under ``freeze``: with a diagonal (or no) map that channel's ``e_i`` is
zeroed in ``Φ̂'ᵀe``; with a full ``B`` every channel mixes into every ``u_j``,
so the whole update pauses while any channel is clipped.

:class:`Actuation` is the frozen description (checked without loading the
compiler, at scenario load), :class:`ActuationParams` the arrays the
compiled step takes; the kernels and the controller wrapper are in
:mod:`lbkan_fmu.actuation_kernels`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lbkan_fmu.errors import ConfigError

# Compile-time constants of the numba kernels in lbkan_fmu.actuation_kernels
# (this file is part of the JIT cache key for that reason).
MAP_NONE, MAP_DIAG, MAP_FULL = 0, 1, 2
#: ``adapt_saturated`` values: leave clipped channels out of the update, or adapt as if unclipped.
FREEZE, CONTINUE = "freeze", "continue"


class ActuationParams(NamedTuple):
    """The arrays of an :class:`Actuation` as the kernels take them.

    ``mode`` (int, ``MAP_*``), ``scale``, ``offset``, ``lo``, ``hi`` (n_u,),
    ``binv`` (n_u, n_u) for ``MAP_FULL`` (else (0, 0)), ``freeze`` (bool).
    """

    mode: int
    scale: np.ndarray
    offset: np.ndarray
    binv: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    freeze: bool


@dataclass(frozen=True)
class Actuation:
    """An input map and limits for ``n_u`` plant inputs (module docstring).

    Parameters
    ----------
    n_u : int
    input_matrix : array_like, shape (n_u, n_u), optional
        ``B``; applied as ``u = B⁻¹ v``.  Exclusive with ``input_scale``.
    input_scale, input_offset : array_like, shape (n_u,) or (1,), optional
    u_min, u_max : array_like, shape (n_u,) or (1,), optional
        Limits in the plant's units (default unbounded).
    adapt_saturated : {"freeze", "continue"}
    """

    n_u: int
    input_matrix: tuple = ()
    input_scale: tuple = ()
    input_offset: tuple = ()
    u_min: tuple = ()
    u_max: tuple = ()
    adapt_saturated: str = FREEZE

    def __post_init__(self):
        if self.adapt_saturated not in (FREEZE, CONTINUE):
            raise ConfigError(f"adapt_saturated: expected \"freeze\" or \"continue\", got {self.adapt_saturated!r}")
        if len(self.input_matrix) and len(self.input_scale):
            raise ConfigError("input_scale: give input_matrix (a full B) or input_scale (its diagonal), not both")
        for key in ("input_scale", "input_offset", "u_min", "u_max"):
            self._vector(key, 0.0)

    def _vector(self, key: str, default: float) -> np.ndarray:
        values = np.array(getattr(self, key), dtype=float).reshape(-1)
        if values.size == 0:
            return np.full(self.n_u, default)
        if values.size == 1:
            return np.full(self.n_u, values[0])
        if values.size != self.n_u:
            raise ConfigError(f"{key}: expected {'1 value' if self.n_u == 1 else f'1 or {self.n_u} values'} (one per plant input), got {values.size}")
        return values

    @property
    def identity(self) -> bool:
        """Nothing set: ``u = v``, unbounded (the run need not go through this layer at all)."""
        return not any(len(getattr(self, k)) for k in ("input_matrix", "input_scale", "input_offset", "u_min",
                                                       "u_max"))

    @property
    def limited(self) -> bool:
        p = self.params
        return bool(np.isfinite(p.lo).any() or np.isfinite(p.hi).any())

    @property
    def params(self) -> ActuationParams:
        scale, offset = self._vector("input_scale", 1.0), self._vector("input_offset", 0.0)
        lo, hi = self._vector("u_min", -np.inf), self._vector("u_max", np.inf)
        bad = np.flatnonzero(~(lo < hi))
        if bad.size:
            i = bad[0]
            raise ConfigError(f"u_min: must be below u_max for every input, got {lo[i]} >= {hi[i]} for input {i + 1}")
        if np.any(scale == 0.0):
            raise ConfigError(f"input_scale: expected non-zero values, got {scale.tolist()}")
        binv = np.zeros((0, 0))
        mode = MAP_DIAG if len(self.input_scale) or len(self.input_offset) else MAP_NONE
        if len(self.input_matrix):
            binv = inverse(self.input_matrix, self.n_u)
            mode = MAP_FULL
        return ActuationParams(mode, scale, offset, binv, lo, hi, self.adapt_saturated == FREEZE)


def inverse(matrix, n: int, key: str = "input_matrix") -> np.ndarray:
    """``B⁻¹`` of an n×n ``matrix``; a ConfigError naming ``key`` for a wrong shape or a singular ``B``."""
    try:
        B = np.array(matrix, dtype=float)
    except ValueError:
        raise ConfigError(f"{key}: expected {n} rows of {n} numbers, got rows of different lengths") from None
    if B.shape != (n, n):
        raise ConfigError(f"{key}: expected {n}x{n} (one row and column per plant input), got shape {B.shape}")
    # Singular, or so close to it that B⁻¹ v would amplify rounding beyond use.
    if not np.all(np.isfinite(B)) or np.linalg.matrix_rank(B) < n or np.linalg.cond(B) > 1e12:
        raise ConfigError(f"{key}: must be invertible, got a singular matrix (rank {np.linalg.matrix_rank(B)} of {n},"
                          f" condition number {np.linalg.cond(B):.3g})")
    return np.linalg.inv(B)
