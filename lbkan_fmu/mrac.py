"""Direct model-reference adaptive control (MRAC), the classical adaptive rival (SPEC §5.1).

For the plant as every controller here sees it, ``ẋ = f(x) + B v`` (``v`` the controller's output;
the input map of :mod:`lbkan_fmu.actuation` turns it into the plant's ``u``, so in this ``v``-space
``B = I`` unless a ``b`` is given), the reference model ``ẋm = Am xm + Bm r`` (``Am`` Hurwitz) is
driven by ``r = Bm⁻¹(ẋd − Am xd)``, for which ``xm = xd`` is a solution: ``xm → xd``.  The law

    v = Kxᵀ x + Krᵀ r + θᵀ φ(x),          φ(x) = [x; 1] (default), [1] or nothing,
    K̇x = −Γx x eᵀ P B,   K̇r = −Γr r eᵀ P B,   θ̇ = −Γθ φ eᵀ P B,      e = x − xm,

with ``P`` from ``Amᵀ P + P Am = −Q``, is the Lyapunov design of Ioannou & Sun (Robust Adaptive
Control, ch. 6) and Lavretsky & Wise (Robust and Adaptive Control, ch. 9): with ideal gains
``A + B Kx*ᵀ = Am``, ``B Kr*ᵀ = Bm`` (a linear ``f = A x``), ``V = eᵀPe + Σ tr(ΔKᵀ Γ⁻¹ ΔK)`` has
``V̇ = −eᵀQe``.  The stacked ``Θ = [Kx; Kr; θ]`` is kept in one ball ``‖Θ‖ ≤ θ̄`` by the projection
and the rescale of :mod:`lbkan_fmu.law` (Γ-weighted, :mod:`lbkan_fmu.mrac_kernels`).

Discrete form at the control step ``h`` (the kernel's docstring has every line): ``Θ`` by forward
Euler like the network controllers' update, ``xm`` by the exact step of the reference model with
``r`` held, ``xm(0) = x(0)``.  ``Φ̂ = Am x − B(Kxᵀx + θᵀφ)``: the drift the current gains match
exactly (``f − Φ̂ = 0`` at the ideal gains), so ``rms_f`` reads as for Lb-KAN.

:class:`MRACController` is the shell (the controller contract, :mod:`lbkan_fmu.protocol`); the
design (:class:`~lbkan_fmu.mrac_design.MRACDesign`) and :func:`~lbkan_fmu.mrac_design.reference_step`,
the same step in NumPy matrices (the tests' independent statement), are in :mod:`lbkan_fmu.mrac_design`.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.controller import checked_params
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.lyapunov import KernelState
from lbkan_fmu.mrac_design import MRACDesign, design, reference_step
from lbkan_fmu.mrac_kernels import EM2, EM2_SS, N_SS, STEP, XM, mrac_step, mrac_step_actuated
from lbkan_fmu.networks.kinds import KIND_MRAC
from lbkan_fmu.protocol import Sample

__all__ = ["MRACController", "MRACDesign", "design", "reference_step"]

class MRACController:
    """The MRAC law of :class:`MRACDesign` stepped at ``dt`` (module docstring); the controller contract.

    Parameters
    ----------
    mrac : MRACDesign
    dt : float
        The control step (the adaptation's Euler step and the reference model's exact step).
    theta0 : ndarray, shape (q·n,), optional
        ``Θ(0)`` row-major (default zeros: no prior knowledge of the plant).
    steady_from : float
        Start of the window of :meth:`model_error`'s steady rms (s after the first step).
    name : str
    """

    def __init__(self, mrac: MRACDesign, dt: float, theta0=None, steady_from: float = 0.0, name: str = "mrac"):
        if not dt > 0:
            raise ConfigError(f"control step dt must be > 0, got {dt}")
        self.design, self.dt, self.name, self.n = mrac, float(dt), name, mrac.n
        n, q = mrac.n, mrac.rows
        self.p_size = q * n
        phi_m, gamma_m = mrac.reference_model_step(self.dt)
        bm_inv = np.linalg.inv(mrac.bm)
        blocks = (mrac.am, bm_inv, bm_inv @ mrac.am, mrac.b.T @ mrac.p, mrac.b, phi_m, gamma_m)
        self._fp = np.concatenate([*(m.reshape(-1) for m in blocks), mrac.row_gains()])
        k_steady = max(0, int(np.ceil(steady_from / self.dt - 1e-9)))
        self._ip = np.array([n, mrac.n_phi, int(mrac.regressor == "state_bias"), k_steady], dtype=np.int64)
        self._gains = np.array([0.0, 0.0, 0.0, mrac.theta_bar])
        self._theta0 = self._checked(np.zeros(self.p_size) if theta0 is None else theta0)
        self._theta = self._theta0.copy()
        self._state = np.zeros(XM + n)
        self._work = np.zeros(3 * n + q)
        self._g = np.zeros(0)
        self._e, self._u, self._phi = np.zeros(n), np.zeros(n), np.zeros(n)
        self._ranges = np.empty((2, 0))
        self._ready = self._stepped = False
        self.theta_norm = float(np.linalg.norm(self._theta))

    def _checked(self, theta) -> np.ndarray:
        return checked_params(theta, self.p_size, self.name)

    def reset(self, theta0=None) -> None:
        """Back to ``Θ(0)`` (or ``theta0``, kept for later resets), the reference model to restart at the next ``x``."""
        self._theta0 = self._theta0 if theta0 is None else self._checked(theta0)
        self._theta[:] = self._theta0
        self._state[:] = 0.0          # started = 0: xm ← x at the next step; the model-error sums
        self.theta_norm = float(np.linalg.norm(self._theta))
        self._ready, self._stepped = True, False

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        return self._stepped_to(mrac_step(x, xd, xd_dot, self._theta, self._state, self._ip, self._fp, self._work,
                                          self._g, self._e, self._gains, self.dt, self._u, self._phi))

    def step_actuated(self, t, x, xd, xd_dot, act, u, clipped, counts) -> np.ndarray:
        """:meth:`step` with the input map and limits ``act`` inside (:func:`~lbkan_fmu.mrac_kernels.mrac_step_actuated`);
        fills ``u``, ``clipped``, ``counts``; returns the law's ``v``."""
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        return self._stepped_to(mrac_step_actuated(x, xd, xd_dot, self._theta, self._state, self._ip, self._fp,
                                                   self._work, self._g, self._e, self._gains, self.dt, self._u,
                                                   self._phi, act, u, clipped, counts))

    def _stepped_to(self, theta_norm: float) -> np.ndarray:
        """After a kernel step: ``‖Θ‖`` kept, ``Φ̂`` valid; the law's output."""
        self.theta_norm, self._stepped = theta_norm, True
        return self._u

    @property
    def phi_hat(self):
        """``Φ̂`` of the last step (n,), None before the first."""
        return self._phi if self._stepped else None

    @property
    def u(self) -> np.ndarray:
        """The law's output of the last step (n,), the array :meth:`step` returns (written by compiled loops too)."""
        return self._u

    @property
    def sample(self) -> Sample:
        return Sample(self.phi_hat, self.theta_norm, self._theta, self._ranges)

    @property
    def xm(self) -> np.ndarray:
        """The reference model's state for the next sample (n,), live (valid after the first step)."""
        return self._state[XM:]

    @property
    def gains(self) -> np.ndarray:
        """``Θ = [Kx; Kr; θ]`` (q, n): a view of the live parameters."""
        return self._theta.reshape(self.design.rows, self.n)

    def get_params(self) -> np.ndarray:
        return self._theta.copy()

    def set_params(self, theta) -> None:
        self._theta[:] = self._checked(theta)
        self.theta_norm = float(np.linalg.norm(self._theta))

    def model_error(self) -> dict:
        """``rms_em`` and ``rms_em_ss``: the rms of ``‖x − xm‖`` over every sample and from ``steady_from``
        (the Recorder's definitions, docs/method.md §6; NaN without samples), for the run's summary."""
        s = self._state
        rms = lambda total, m: float(np.sqrt(total / m)) if m > 0 else float("nan")
        return {"rms_em": rms(s[EM2], s[STEP]), "rms_em_ss": rms(s[EM2_SS], s[N_SS])}

    def kernel_arrays(self) -> KernelState:
        """The arrays a compiled loop drives (:class:`lbkan_fmu.lyapunov.KernelState`, ``kind = KIND_MRAC``);
        call :meth:`sync_after_kernel` when it is done."""
        if not self._ready:
            raise RuntimeError(f"{self.name}: kernel_arrays() called before reset()")
        return KernelState(KIND_MRAC, self._theta, self._state, self._ip, self._fp, self._work, self._g, self._gains,
                           self._phi, self._ranges)

    def sync_after_kernel(self) -> None:
        """Refresh ``‖Θ‖`` after a compiled loop advanced the parameters in place."""
        self.theta_norm = float(np.linalg.norm(self._theta))
        self._stepped = True
