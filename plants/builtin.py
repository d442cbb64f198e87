"""The shell the built-in plants share: options checked once, the reset/step/close life cycle.

:class:`plants.FourStatePlant` and :class:`plants.linear.LinearPlant` differ only in their model
(the compiled ``advance`` of each module and its ``drift``); the contract of :mod:`plants.protocol`
— ``reset`` before ``step``, nothing after ``close``, ``x0`` checked where it enters — is kept here
once.  A subclass sets ``n``, ``label``, ``input_names``, ``output_names`` and implements
:meth:`BuiltinPlant.advance` and ``drift``.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError

#: The integrators of the built-in plants, as the compiled steps take them (numba folds them as
#: constants, so this file is part of the JIT cache key: lbkan_fmu.jit hashes files that name numba).
EULER, RK4 = 0, 1
INTEGRATORS = {"euler": EULER, "rk4": RK4}


def integrator_code(integrator: str, n_substeps: int) -> tuple[int, int]:
    """``(INTEGRATORS[integrator], n_substeps)``; a ConfigError naming the option otherwise."""
    if integrator not in INTEGRATORS:
        raise ConfigError(f"plant integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    if int(n_substeps) < 1:
        raise ConfigError(f"plant n_substeps must be >= 1, got {n_substeps}")
    return INTEGRATORS[integrator], int(n_substeps)


class BuiltinPlant:
    """The life cycle of a built-in plant whose state is ``self._x`` (shape (n,)).

    Subclasses call :meth:`_start` at the end of their ``__init__`` and implement ``advance(t, h, u)``,
    which integrates ``self._x`` in place over ``[t, t + h]`` with ``u`` held.
    """

    n: int
    label: str

    def _start(self, x0) -> None:
        self.x0 = self._state(x0)
        self._x = np.zeros(self.n)
        self._live = False
        self._closed = False

    def _state(self, x0) -> np.ndarray:
        x0 = np.array(x0, dtype=float, copy=True)
        if x0.shape != (self.n,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"{self.label} x0 must be {self.n} finite numbers, got {np.ravel(x0).tolist()}")
        return x0

    def reset(self, x0=None) -> np.ndarray:
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}: reset() after close()")
        self._x[:] = self.x0 if x0 is None else self._state(x0)
        self._live = True
        return self._x.copy()

    def step(self, t: float, h: float, u) -> np.ndarray:
        if not self._live:
            raise RuntimeError(f"{type(self).__name__}: step() before reset() or after close()")
        self.advance(t, h, u)
        return self._x

    def advance(self, t: float, h: float, u) -> None:
        raise NotImplementedError

    def set_x(self, x) -> None:
        """Overwrite the current state (after a compiled loop advanced a copy of it)."""
        self._x[:] = x

    def close(self) -> None:
        self._live = False
        self._closed = True
