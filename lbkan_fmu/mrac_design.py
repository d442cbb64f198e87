"""The design of an MRAC law (:mod:`lbkan_fmu.mrac`): the checked numbers, ``P``, the reference model's step.

Free of the compiler (the scenario loader checks ``[controller.mrac]`` with it); also
:func:`reference_step`, one sample of the law in NumPy matrices, independent of the kernel
(:mod:`lbkan_fmu.mrac_kernels`) that the tests check against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbkan_fmu.errors import ConfigError, require

#: ``‖Θ‖² ≥ ON_BALL·θ̄²`` counts as on the ball (:mod:`lbkan_fmu.mrac_kernels`, which takes it from here).
ON_BALL = 1.0 - 1e-12

#: ``regressor`` choices: ``φ(x)``'s rows.
REGRESSORS = {"state_bias": "[x; 1]", "bias": "[1]", "none": "nothing"}


def hurwitz_message(am) -> str:
    """``""`` when ``am`` is a square Hurwitz matrix, else what is wrong with it (one line)."""
    am = np.asarray(am, dtype=float)
    if am.ndim != 2 or am.shape[0] != am.shape[1] or not np.all(np.isfinite(am)):
        return f"expected a square matrix of finite numbers, got shape {am.shape}"
    eig = np.linalg.eigvals(am)
    if np.max(eig.real) < 0:
        return ""
    shown = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if z.imag else f"{z.real:.4g}" for z in eig)
    return f"must be Hurwitz (every eigenvalue with a negative real part), got eigenvalues {shown}"


@dataclass(frozen=True)
class MRACDesign:
    """The numbers of an MRAC law for ``n`` states (module docstring); checked at construction.

    Parameters
    ----------
    am, bm : ndarray, shape (n, n)
        The reference model (``Am`` Hurwitz, ``Bm`` invertible).
    q : ndarray, shape (n, n)
        ``Q`` of the Lyapunov equation (symmetric positive definite).
    b : ndarray, shape (n, n)
        The input matrix in ``v``-space (the identity for ``ẋ = f + v``).
    gammas : tuple of 3 floats
        ``Γx = γx I``, ``Γr = γr I``, ``Γθ = γθ I``.
    theta_bar : float
        Radius of the ball of the stacked ``(Kx, Kr, θ)``.
    regressor : {"state_bias", "bias", "none"}
    """

    am: np.ndarray
    bm: np.ndarray
    q: np.ndarray
    b: np.ndarray
    gammas: tuple
    theta_bar: float
    regressor: str = "state_bias"

    def __post_init__(self):
        bad = hurwitz_message(self.am)
        if bad:
            raise ConfigError(f"mrac: am: {bad}")
        n = np.shape(self.am)[0]
        for key in ("bm", "q", "b"):
            m = np.asarray(getattr(self, key), dtype=float)
            if m.shape != (n, n) or not np.all(np.isfinite(m)):
                raise ConfigError(f"mrac: {key}: must be a finite {n}x{n} matrix, got shape {m.shape}")
            object.__setattr__(self, key, m)
        object.__setattr__(self, "am", np.asarray(self.am, dtype=float))
        for key in ("bm", "b"):
            if np.linalg.matrix_rank(getattr(self, key)) < n:
                raise ConfigError(f"mrac: {key}: must be invertible, got a singular matrix")
        require((
            (np.allclose(self.q, self.q.T) and np.min(np.linalg.eigvalsh(self.q)) > 0,
             "q: must be symmetric positive definite"),
            (len(self.gammas) == 3 and all(g > 0 for g in self.gammas),
             f"gammas: must be 3 numbers > 0 (γx, γr, γθ), got {list(self.gammas)}"),
            (self.theta_bar > 0, f"theta_bar: must be > 0, got {self.theta_bar}"),
            (self.regressor in REGRESSORS, f"regressor: must be one of {list(REGRESSORS)}, got {self.regressor!r}"),
        ), "mrac")

    @property
    def n(self) -> int:
        return self.am.shape[0]

    @property
    def n_phi(self) -> int:
        """Rows of ``φ(x)``."""
        return {"state_bias": self.n + 1, "bias": 1, "none": 0}[self.regressor]

    @property
    def rows(self) -> int:
        """Rows ``q = 2n + nφ`` of the stacked ``Θ = [Kx; Kr; θ]``."""
        return 2 * self.n + self.n_phi

    @property
    def p(self) -> np.ndarray:
        """``P`` (n, n) of ``Amᵀ P + P Am = −Q``."""
        from scipy.linalg import solve_continuous_lyapunov

        return solve_continuous_lyapunov(self.am.T, -self.q)

    def reference_model_step(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(Φm, Γm)``: ``xm(t + h) = Φm xm(t) + Γm r`` for ``r`` held over the step (matrix exponential)."""
        from scipy.linalg import expm

        n = self.n
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n], M[:n, n:] = self.am, self.bm
        E = expm(M * h)
        return E[:n, :n], E[:n, n:]

    def row_gains(self) -> np.ndarray:
        """``γ_i`` of each row of ``Θ`` (q,): ``Γ = diag`` of them."""
        gx, gr, gt = self.gammas
        return np.concatenate([np.full(self.n, gx), np.full(self.n, gr), np.full(self.n_phi, gt)])

    def ideal_gains(self, A) -> np.ndarray:
        """``Θ* = [Kx*; Kr*; 0]`` for a linear drift ``f = A x``: ``Kx* = (B⁻¹(Am − A))ᵀ``, ``Kr* = (B⁻¹Bm)ᵀ``."""
        binv = np.linalg.inv(self.b)
        return np.vstack([(binv @ (self.am - np.asarray(A, dtype=float))).T, (binv @ self.bm).T,
                          np.zeros((self.n_phi, self.n))])


def design(n: int, am=None, bm=None, q=None, b=None, rate: float = 10.0, gammas=(1000.0, 1000.0, 1000.0),
           theta_bar: float = 100.0, regressor: str = "state_bias") -> MRACDesign:
    """An :class:`MRACDesign`; ``am`` default ``−rate·I``, ``bm`` ``rate·I``, ``q`` ``I``, ``b`` ``I``.

    ``q`` may be one value or ``n`` values (a diagonal) as well as a matrix.
    """
    def square(m, default, key):
        if m is None or np.size(m) == 0:
            return default
        m = np.asarray(m, dtype=float)
        if m.ndim == 2 and m.shape != (n, n):
            raise ConfigError(f"mrac: {key}: expected a {n}x{n} matrix (one row and column per state), "
                              f"got shape {m.shape}")
        if m.ndim == 2:
            return m
        if m.size not in (1, n):
            raise ConfigError(f"mrac: {key}: expected 1 or {n} values (a diagonal) or an {n}x{n} matrix, got {m.size}")
        return np.diag(np.broadcast_to(m.reshape(-1), (n,)))

    if not rate > 0:
        raise ConfigError(f"mrac: rate: must be > 0, got {rate}")
    eye = np.eye(n)
    return MRACDesign(square(am, -rate * eye, "am"), square(bm, rate * eye, "bm"), square(q, eye, "q"),
                      square(b, eye, "b"),
                      tuple(float(g) for g in gammas), float(theta_bar), regressor)


def reference_step(mrac: MRACDesign, h: float, Theta, xm, x, xd, xd_dot):
    """One sample of the law in NumPy matrices, independent of the kernel: ``(v, Θ⁺, xm⁺, e_m, Φ̂)``.

    ``Theta`` (q, n), ``xm`` (n,) the reference model's state at this sample (``x`` at the first).
    """
    n = mrac.n
    A_m, B = mrac.am, mrac.b
    r = np.linalg.solve(mrac.bm, xd_dot - A_m @ xd)
    phi = {"state_bias": np.append(x, 1.0), "bias": np.ones(1), "none": np.zeros(0)}[mrac.regressor]
    omega = np.concatenate([x, r, phi])
    Kx, Kr, th = Theta[:n], Theta[n:2 * n], Theta[2 * n:]
    v = Kx.T @ x + Kr.T @ r + th.T @ phi
    em = x - xm
    G = np.diag(mrac.row_gains())
    tau = -G @ np.outer(omega, em @ mrac.p @ B)
    inner = float(np.sum(Theta * tau))
    if np.sum(Theta * Theta) >= ON_BALL * mrac.theta_bar ** 2 and inner > 0:
        tau = tau - inner / float(np.sum(Theta * (G @ Theta))) * (G @ Theta)
    new = Theta + h * tau
    norm = np.linalg.norm(new)
    if norm > mrac.theta_bar:
        new = new * (mrac.theta_bar / norm)
    phi_m, gamma_m = mrac.reference_model_step(h)
    return v, new, phi_m @ xm + gamma_m @ r, em, A_m @ x - B @ (Kx.T @ x + th.T @ phi)
