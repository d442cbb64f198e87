"""Desired trajectories ``xd(t)`` and ``ẋd(t)`` for the master.

A reference is any callable ``r(t) -> (xd, xd_dot)`` with arrays of shape
``(n,)``; the returned arrays may be reused at the next call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cosim.loop.signals import (SINUSOID, ReferenceParams, reference_into, reference_params, signal_accel_into,
                                signal_params, sinusoid_into)
from lbkan_fmu.jit import inline_kernel, kernel


class SinusoidParams(NamedTuple):
    """A :class:`Sinusoid`'s numbers for a compiled loop: ``a, b, c`` (n,) and ``offset``."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    offset: float


@inline_kernel
def accel_into(t, ref, xdd):
    """``ẍd`` (n,) of any reference at ``t``: the sinusoid's ``−a b² sin(b t + c)``, the test signals'
    :func:`cosim.loop.signals.signal_accel_into`."""
    if ref.kind == SINUSOID:
        for i in range(xdd.shape[0]):
            xdd[i] = -ref.a[i] * ref.b[i] * ref.b[i] * np.sin(ref.b[i] * t + ref.c[i])
    else:
        signal_accel_into(t, ref, xdd)


@inline_kernel
def reference2_into(t, ref, xd, xd_dot):
    """A second-order plant's reference (n channels in ``ref``) into ``xd = [qd; q̇d]`` and
    ``xd_dot = [q̇d; q̈d]`` (each (2n,)): :func:`reference_into` and :func:`accel_into`."""
    n = xd.shape[0] // 2
    reference_into(t, ref, xd[:n], xd[n:])
    for i in range(n):
        xd_dot[i] = xd[n + i]
    accel_into(t, ref, xd_dot[n:])


@inline_kernel
def targets_into(t, second, ref, xd, xd_dot):
    """The compiled loops' targets at ``t``: :func:`reference2_into` for a second-order controller
    (``second``), else :func:`reference_into`."""
    if second:
        reference2_into(t, ref, xd, xd_dot)
    else:
        reference_into(t, ref, xd, xd_dot)


@kernel
def reference2_at(t, ref, xd, xd_dot):
    """:func:`reference2_into` for a Python caller (:class:`SecondOrder`, every step of the generic loop)."""
    reference2_into(t, ref, xd, xd_dot)


@kernel
def reference_at(t, ref, xd, xd_dot):
    """:func:`reference_into` for a Python caller (:class:`Signal`, every step of the generic loop)."""
    reference_into(t, ref, xd, xd_dot)


@kernel
def sinusoid_at(t, a, b, c, offset, xd, xd_dot):
    """:func:`cosim.loop.signals.sinusoid_into` for a Python caller (:class:`Sinusoid`, every step of the
    generic loop): the compiled loops' kernel, so every loop gives the same doubles.

    The arrays and the offset come as they are and the record is built inside: numba types a named
    tuple of arrays several times slower than its fields.  It replaced seven numpy calls with ``out=``:
    the generic master step went to 0.80–0.82 of what it was (docs/speed/index.md, *The house*; the
    sittings' log has 17.7 → 14.5 µs on the VM before).
    """
    sinusoid_into(t, SinusoidParams(a, b, c, offset), xd, xd_dot)


@dataclass(frozen=True)
class Sinusoid:
    """``xd_i(t) = offset + a_i sin(b_i t + c_i)``; ``a, b, c`` of shape ``(n,)``."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    offset: float = 0.0

    def __post_init__(self):
        for name in ("a", "b", "c"):        # the kernel's types: float64, C order
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "offset", float(self.offset))
        for name in ("_xd", "_xd_dot"):
            object.__setattr__(self, name, np.empty(len(self.a)))

    def __call__(self, t: float):
        sinusoid_at(float(t), self.a, self.b, self.c, self.offset, self._xd, self._xd_dot)
        return self._xd, self._xd_dot

    def params(self) -> SinusoidParams:
        return SinusoidParams(self.a, self.b, self.c, float(self.offset))

    def kernel_params(self) -> ReferenceParams:
        """The record of the compiled loops (:func:`reference_into`)."""
        return reference_params(SINUSOID, len(self.a), self.a, self.b, self.c, float(self.offset))

    def summary(self) -> dict:
        """What ``summary.json`` says of the reference: the drawn ``a``, ``b``, ``c``."""
        return {"a": self.a.tolist(), "b": self.b.tolist(), "c": self.c.tolist()}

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


class _Evaluated:
    """A reference the generic loop evaluates with the kernel the compiled loops inline (``at``, on the
    record ``kernel_params()``), so every loop gives the same numbers."""

    def _hold(self, at, params, n: int):
        self._at, self._p = at, params
        self._xd, self._xd_dot = np.empty(n), np.empty(n)

    def __call__(self, t: float):
        self._at(float(t), self._p, self._xd, self._xd_dot)
        return self._xd, self._xd_dot

    def kernel_params(self) -> ReferenceParams:
        return self._p


class Signal(_Evaluated):
    """A test-signal reference (step, ramp, square, multisine, file) for the generic loop: :func:`reference_at`
    on its :class:`cosim.loop.signals.ReferenceParams`."""

    def __init__(self, kind: str, params: ReferenceParams, n: int):
        self.kind = kind
        self._hold(reference_at, params, n)

    def params(self):
        """The search loops take the sinusoid's :class:`SinusoidParams` only: a one-line error for the others."""
        from lbkan_fmu.errors import ConfigError

        raise ConfigError(f"[reference] kind = {self.kind!r}: the initialisation searches run the sinusoid only "
                          f"(kind = \"sinusoid\")")

    def summary(self) -> dict:
        """``{"kind": ...}``: the signal is the scenario's (nothing is drawn)."""
        return {"kind": self.kind}


class SecondOrder(_Evaluated):
    """The reference of a second-order plant: ``(xd, xd_dot) = ([qd; q̇d], [q̇d; q̈d])``, each (2n,).

    ``base`` is the n-channel reference of the positions (a :class:`Sinusoid` or :class:`Signal`);
    :func:`reference2_at` evaluates its record, the kernel the compiled loops inline.
    """

    order = 2

    def __init__(self, base):
        self.base = base
        params = base.kernel_params()
        self._hold(reference2_at, params, 2 * params.a.shape[0])

    def params(self):
        return self.base.params()

    def summary(self) -> dict:
        return self.base.summary()


def reference_for(cfg, n: int, rng: np.random.Generator, names: tuple[str, ...] = (), order: int = 1):
    """The run's reference from its ``[reference]`` (``cfg``): a drawn :class:`Sinusoid` or a :class:`Signal`
    of n channels, wrapped in :class:`SecondOrder` for ``order = 2`` (n the positions).

    Only the sinusoid draws from ``rng`` (the reference's own stream), as before the other kinds.
    """
    base = Sinusoid.draw(cfg, n, rng) if cfg.kind == "sinusoid" else Signal(cfg.kind, signal_params(cfg, n, names), n)
    return SecondOrder(base) if order == 2 else base
