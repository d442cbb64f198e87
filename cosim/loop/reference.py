"""Desired trajectories ``xd(t)`` and ``ẋd(t)`` for the master.

A reference is any callable ``r(t) -> (xd, xd_dot)`` with arrays of shape
``(n,)``; the returned arrays may be reused at the next call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import inline_kernel


class SinusoidParams(NamedTuple):
    """A :class:`Sinusoid`'s numbers for a compiled loop: ``a, b, c`` (n,) and ``offset``."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    offset: float


@inline_kernel
def sinusoid_into(t, ref, xd, xd_dot):
    """``xd = offset + a sin(b t + c)`` and ``ẋd = a b cos(b t + c)`` of ``ref`` (:class:`SinusoidParams`)."""
    sn = cs = arg = np.nan
    for i in range(xd.shape[0]):
        a = ref.b[i] * t + ref.c[i]
        # The paper draws one (a, b, c) for every component: the sine and cosine once, not n times.
        if not a == arg:
            arg = a
            sn, cs = np.sin(arg), np.cos(arg)
        xd[i] = ref.a[i] * sn + ref.offset
        xd_dot[i] = ref.a[i] * ref.b[i] * cs


@dataclass(frozen=True)
class Sinusoid:
    """``xd_i(t) = offset + a_i sin(b_i t + c_i)``; ``a, b, c`` of shape ``(n,)``."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    offset: float = 0.0

    def __post_init__(self):
        # Called every step of the generic loop: no temporaries (a b is the same product each call).
        for name in ("_xd", "_xd_dot", "_arg"):
            object.__setattr__(self, name, np.empty(len(self.a)))
        object.__setattr__(self, "_ab", self.a * self.b)

    def __call__(self, t: float):
        arg, xd, xd_dot = self._arg, self._xd, self._xd_dot
        np.multiply(self.b, t, out=arg)
        np.add(arg, self.c, out=arg)
        np.sin(arg, out=xd)
        np.multiply(xd, self.a, out=xd)
        np.add(xd, self.offset, out=xd)
        np.cos(arg, out=xd_dot)
        np.multiply(xd_dot, self._ab, out=xd_dot)
        return xd, xd_dot

    def params(self) -> SinusoidParams:
        return SinusoidParams(self.a, self.b, self.c, float(self.offset))

    @classmethod
    def draw(cls, cfg, n: int, rng: np.random.Generator) -> "Sinusoid":
        """Draw ``(a, b, c)`` from ``rng`` as ``cfg`` (a ``ReferenceConfig``) says.

        The draws are made in the order a, b, c; one value each broadcast to all
        components unless ``cfg.per_component``.
        """
        size = n if cfg.per_component else 1
        a = rng.uniform(*cfg.amplitude, size=size)
        b = rng.uniform(*cfg.frequency, size=size)
        c = rng.uniform(*cfg.phase, size=size)
        full = lambda v: np.broadcast_to(v, (n,)).astype(float)
        return cls(full(a), full(b), full(c), float(cfg.offset))
