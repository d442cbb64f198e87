"""The controller every linear rival runs as: a :class:`~lbkan_fmu.linear.form.LinearLaw` behind the Controller contract.

:meth:`LawController.step` (and :meth:`~LawController.step_actuated`, the map and limits inside
so that the anti-windup of the same step knows the clipped channels) is a numpy implementation of
the law written apart from the compiled kernel (:mod:`lbkan_fmu.linear.kernels`), which the
compiled loops drive through :meth:`~LawController.kernel_arrays`; the tests hold one against the
other.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.actuation import MAP_DIAG, MAP_FULL
from lbkan_fmu.constant import WithoutParams
from lbkan_fmu.linear.form import LinearLaw, pack
from lbkan_fmu.protocol import Sample


def _work_size(n: int, nz: int) -> int:
    return 3 * n + nz + n * (n + 1)        # lbkan_fmu.linear.kernels.work_size, without importing numba


class LawController(WithoutParams):
    """Steps a :class:`LinearLaw` (its docstring is the step); no adapted parameters.

    Parameters
    ----------
    law : LinearLaw

    Attributes
    ----------
    law : LinearLaw
    margins : dict or None
        Per-channel gain and phase margins of the design (set by the design modules), for the summary.
    u : ndarray, shape (n,)
        The law's last ``v`` (the buffer ``step`` returns and a compiled loop fills).
    """

    def __init__(self, law: LinearLaw):
        self.law = law
        self.name, self.n = law.name, int(law.n)
        self.margins = None
        n, nz = law.n, law.nz
        self._z = law.z0.copy()
        self._e, self._v, self._phi = np.empty(n), np.zeros(n), np.zeros(n)
        self.u = self._v        # the law's output buffer, as LyapunovController's: where a compiled loop writes v
        self._ip, self._fp = pack(law)
        self._work = np.zeros(_work_size(n, nz))
        self._ready = self._stepped = False

    def reset(self, theta0=None) -> None:
        if theta0 is not None:
            self.set_params(theta0)
        self._z[:] = self.law.z0
        self._phi[:] = 0.0
        self._ready, self._stepped = True, False

    def _schedule(self, s: float):
        """``(D, A_f, b0)`` at the schedule variable ``s`` (piecewise linear, held at the ends)."""
        L, grid = self.law, self.law.s_grid
        if grid.size == 1 or s <= grid[0]:
            return L.D[0], L.A_f[0], L.b0[0]
        if s >= grid[-1]:
            return L.D[-1], L.A_f[-1], L.b0[-1]
        j = int(np.searchsorted(grid, s, side="right")) - 1
        w = (s - grid[j]) / (grid[j + 1] - grid[j])
        if w == 0.0:
            return L.D[j], L.A_f[j], L.b0[j]
        return tuple((1.0 - w) * M[j] + w * M[j + 1] for M in (L.D, L.A_f, L.b0))

    def _law(self, x, xd, xd_dot) -> np.ndarray:
        """Steps 1–3: ``e``, ``Φ̂``; returns ``v`` (an internal buffer)."""
        L = self.law
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        e = self._e
        np.subtract(x, xd, out=e)
        D, A_f, b0 = self._schedule(float(xd[L.schedule_index]))
        if L.feedforward == "model":
            ff = xd_dot - (A_f @ xd + b0)
            if self._ip[6]:
                ff = L.G @ ff
            self._phi[:] = A_f @ x + b0
        else:
            ff = xd_dot
        self._v[:] = ff - (D @ e + L.C @ self._z)
        self._stepped = True
        return self._v

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        v = self._law(x, xd, xd_dot)
        if self.law.nz:
            self._z[:] = self.law.A @ self._z + self.law.B @ self._e
        return v

    def step_actuated(self, t, x, xd, xd_dot, act, u, clipped, counts) -> np.ndarray:
        """:meth:`step` with the input map and limits ``act`` (an ActuationParams) inside; returns ``v``.

        Fills ``u`` (the input to apply), ``clipped`` and ``counts`` as
        :func:`lbkan_fmu.actuation_kernels.actuate` does, then the law's anti-windup.
        """
        L = self.law
        v = self._law(x, xd, xd_dot)
        if act.mode == MAP_FULL:
            mapped = act.binv @ v + act.offset
        elif act.mode == MAP_DIAG:
            mapped = act.scale * v + act.offset
        else:
            mapped = v.copy()
        u[:] = np.clip(mapped, act.lo, act.hi)
        clipped[:] = (mapped < act.lo) | (mapped > act.hi)
        counts[:-1] += clipped
        counts[-1] += bool(clipped.any())
        if not L.nz:
            return v
        z_new = L.A @ self._z + L.B @ self._e
        if clipped.any():
            if L.anti_windup == "back-calculation":
                if act.mode == MAP_FULL:
                    v_sat = np.linalg.solve(act.binv, u - act.offset)
                elif act.mode == MAP_DIAG:
                    v_sat = (u - act.offset) / act.scale
                else:
                    v_sat = u.copy()
                z_new = z_new + L.K_aw @ (v_sat - v)
            elif L.anti_windup == "freeze":
                ch = L.integrator_channel
                hit = (ch >= 0) & (True if act.mode == MAP_FULL else clipped[np.maximum(ch, 0)])
                z_new[hit] = self._z[hit]
        self._z[:] = z_new
        return v

    @property
    def z(self) -> np.ndarray:
        """The controller state (a copy), shape (nz,)."""
        return self._z.copy()

    @property
    def phi_hat(self):
        return self._phi if self._ready and self._stepped else None

    @property
    def sample(self) -> Sample:
        return Sample.estimate_only(self.phi_hat)

    @property
    def who(self) -> str:
        """The name :class:`~lbkan_fmu.constant.WithoutParams` gives a non-empty ``set_params``."""
        return self.name

    def kernel_arrays(self):
        """The arrays a compiled loop drives (:class:`lbkan_fmu.lyapunov.KernelState`, kind ``KIND_LINEAR``):
        ``state`` is ``z``, ``ip``/``fp`` the packed law (:func:`lbkan_fmu.linear.form.pack`).

        Call :meth:`sync_after_kernel` when the loop is done.
        """
        from lbkan_fmu.lyapunov import KernelState
        from lbkan_fmu.networks.kinds import KIND_LINEAR

        if not self._ready:
            raise RuntimeError(f"{self.name}: kernel_arrays() called before reset()")
        return KernelState(KIND_LINEAR, np.zeros(0), self._z, self._ip, self._fp, self._work, np.zeros(0),
                           np.zeros(4), self._phi, np.zeros((2, 0)))

    def sync_after_kernel(self) -> None:
        """After a compiled loop advanced ``z`` and ``Φ̂`` in place."""
        self._stepped = True
