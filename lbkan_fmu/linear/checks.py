"""Validation of the linear baseline's numbers: every bad value is a one-line :class:`ConfigError` naming it."""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError


def floats(v, name: str) -> np.ndarray:
    """A float array copy of ``v``; anything that is not numbers is a ConfigError naming ``name``."""
    try:
        return np.array(v, dtype=float, copy=True)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numbers, got {v!r}") from None


def vector(v, n: int, name: str) -> np.ndarray:
    """``v`` as a finite float vector of shape ``(n,)``; ``None`` means zeros."""
    out = np.zeros(n) if v is None else floats(v, name).reshape(-1)
    if out.shape != (n,) or not np.all(np.isfinite(out)):
        raise ConfigError(f"{name} must be {n} finite numbers, got {np.asarray(v).tolist()}")
    return out


def matrix(M, shape: tuple, name: str) -> np.ndarray:
    """``M`` as a finite float array of shape ``shape``."""
    out = floats(M, name)
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise ConfigError(f"{name} must be a finite {shape[0]}x{shape[1]} matrix, got shape {out.shape}")
    return out


def model(A, B, square_B: bool = False):
    """Validated ``(A, B)``: A ``(n, n)``, B ``(n, m)`` (``m = n`` when ``square_B``)."""
    n = np.shape(A)[0] if np.ndim(A) == 2 and np.shape(A)[0] > 0 else 1
    m = n if square_B or np.ndim(B) != 2 else np.shape(B)[1]
    return matrix(A, (n, n), "A"), matrix(B, (n, m), "B")

