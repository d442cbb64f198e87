"""The state map of an FMU plant: the measured state ``x = S y + o`` of the FMU's state variables ``y``.

Signs and units: a plant whose output is in millimetres, or counts the
other way, is measured in the controller's units by a per-state scale ``S``
(diagonal, non-zero) and offset ``o``.  x(0) goes back as
``y0 = (x0 − o) / S`` and the drift as ``f_x = S f_y``
(:class:`plants.fmu.plant.FMUPlant`).
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError


def state_map(path, n: int, scale, offset):
    """``(scale, offset)`` as arrays of n values, or None for the identity (the unmapped hot path)."""
    s = np.ones(n) if scale is None or not len(scale) else np.array(scale, dtype=float).reshape(-1)
    o = np.zeros(n) if offset is None or not len(offset) else np.array(offset, dtype=float).reshape(-1)
    s, o = (np.full(n, v[0]) if v.size == 1 else v for v in (s, o))
    if s.shape != (n,) or o.shape != (n,) or not np.all(np.isfinite(s) & (s != 0)) or not np.all(np.isfinite(o)):
        count = "1 finite number" if n == 1 else f"1 or {n} finite numbers"
        raise ConfigError(f"FMU plant {path}: state_scale and state_offset must be {count} "
                          f"(scale non-zero), got {np.asarray(scale).tolist()} and {np.asarray(offset).tolist()}")
    return None if np.all(s == 1.0) and np.all(o == 0.0) else (s, o)


def mapped_step(step, scale, offset):
    """``step`` with its outputs mapped ``x = scale · y + offset`` into one reused buffer."""
    x = np.empty_like(scale)

    def mapped(t, h, u):
        np.multiply(step(t, h, u), scale, out=x)
        np.add(x, offset, out=x)
        return x
    return mapped
