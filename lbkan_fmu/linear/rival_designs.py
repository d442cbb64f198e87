"""The linear rivals' designs (issue 26): each returns a :class:`~lbkan_fmu.linear.form.LinearLaw`.

Every design takes the plant's continuous linearisation as seen in ``v`` (``ė ≈ A e + B v``,
:func:`lbkan_fmu.linear.design_model.model_for_plant`) and the LQR's feedforward choices
(``"xd_dot"``, or ``"model"`` with ``f_lin(x) = b0 + A x``).  Controller states are discretised by
zero-order hold at the control step ``h`` (``e`` held over the step, what the loop does): an
integrator ``ż = e`` becomes ``z ← z + h e``, a derivative filter ``ẋ_f = N (e − x_f)`` becomes
``x_f ← a x_f + (1 − a) e`` with ``a = exp(−N h)``; static gains are used as designed.

- :func:`lqi`: ``control.lqr`` on ``[[A, 0], [I, 0]], [[B], [0]]`` (``ż = e``), ``v = ff − K_x e − K_i z``.
- :func:`pid`: per channel ``v_i = ff_i − (kp_i e_i + ki_i z_i + kd_i N (e_i − x_f,i))``; gains given,
  or by pole placement on each channel's first-order model ``ė_i = a_ii e_i + b_ii v_i``: the
  PI(D) closed loop ``(1 + b kd) s² + (b kp − a) s + b ki`` gets the double pole ``−ω``.
- :func:`place`: ``K = control.place(A, B, poles)``; from a bandwidth ``ω`` the poles are
  ``−ω (1 + 0.1 i)``, ``i = 0 … n − 1`` (distinct, so any input matrix of full rank takes them).
- :func:`gain_scheduled`: LQR gains at the points of a grid of ``xd[index]``, each on the
  linearisation at ``x_op`` with component ``index`` set to the point; ``D``, ``A_f``, ``b0``
  interpolated piecewise linearly at run time (the law's schedule).

Back-calculation (``k_aw``, 1/s): the integral part ``C z`` is pulled toward the saturated
``v_sat`` at rate ``k_aw``: ``K_aw = −h k_aw C⁺`` (``v = ff − … − C z``, hence the sign).
"""

from __future__ import annotations

import control
import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.design import design_lqr, weight_matrix
from lbkan_fmu.linear.form import ANTI_WINDUPS, LinearLaw


def _feedforward(feedforward: str, A, f_op, x_op, B):
    """``(A_f, b0, G)`` of the law for the feedforward choice (zeros/identity for ``"xd_dot"``)."""
    n = A.shape[0]
    if feedforward != "model":
        return np.zeros((n, n)), np.zeros(n), np.eye(n)
    G = np.eye(n) if np.array_equal(B, np.eye(n)) else np.linalg.pinv(B)
    return A, f_op - A @ x_op, G


def _back_calculation(C, h: float, k_aw: float, anti_windup: str) -> np.ndarray:
    if anti_windup != "back-calculation":
        return np.zeros((C.shape[1], C.shape[0]))
    return -h * k_aw * np.linalg.pinv(C)


def _check_aw(anti_windup: str, k_aw: float, name: str) -> None:
    if anti_windup not in ANTI_WINDUPS:
        raise ConfigError(f"{name}: anti_windup must be one of {list(ANTI_WINDUPS)}, got {anti_windup!r}")
    if not k_aw >= 0:
        raise ConfigError(f"{name}: k_aw must be >= 0, got {k_aw}")


def lqi(A, B, f_op, x_op, h: float, Q, R, q_i, feedforward: str = "xd_dot", anti_windup: str = "freeze",
        k_aw: float = 1.0) -> LinearLaw:
    """LQR with integral action: ``control.lqr`` on the system augmented with ``ż = e``.

    Parameters
    ----------
    A, B : ndarray, shape (n, n)
        The continuous model in ``v``.
    f_op, x_op : ndarray, shape (n,)
        Drift and state at the operating point (the ``"model"`` feedforward).
    h : float
        Control step.
    Q, R : float or array_like
        The state and input weights (as the LQR's).
    q_i : float or array_like
        The weight on the integral states ``z`` (a scalar, n values or (n, n)).
    feedforward, anti_windup : str
    k_aw : float
        Back-calculation rate (1/s).

    Returns
    -------
    LinearLaw
        ``D = K_x``, ``C = K_i``, ``z ← z + h e``; row ``i`` of ``z`` frozen with input ``i``.
    """
    _check_aw(anti_windup, k_aw, "lqi")
    n = A.shape[0]
    Aa = np.block([[A, np.zeros((n, n))], [np.eye(n), np.zeros((n, n))]])
    Ba = np.vstack([B, np.zeros((n, n))])
    Qa = np.block([[weight_matrix(Q, n, "Q", False), np.zeros((n, n))],
                   [np.zeros((n, n)), weight_matrix(q_i, n, "q_i", False)]])
    K = design_lqr(Aa, Ba, Qa, R)
    Kx, Ki = K[:, :n], K[:, n:]
    A_f, b0, G = _feedforward(feedforward, A, f_op, x_op, B)
    return LinearLaw(D=Kx[None], A=np.eye(n), B=h * np.eye(n), C=Ki, K_aw=_back_calculation(Ki, h, k_aw, anti_windup),
                     integrator_channel=np.arange(n), anti_windup=anti_windup, feedforward=feedforward,
                     A_f=A_f[None], b0=b0[None], G=G, s_grid=np.zeros(1), schedule_index=0, h=h, name="lqi")


def per_channel(value, n: int, key: str) -> np.ndarray:
    """One value for every channel, or ``n`` values; else a ConfigError naming ``key``."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        return np.full(n, arr[0])
    if arr.size != n:
        raise ConfigError(f"{key}: expected 1 or {n} values (one per channel), got {arr.size}")
    return arr


def pid_gains(A, B, bandwidth: float, zeta: float, kd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(kp, ki, kd)`` by per-channel pole placement (module docstring): double pole at ``−bandwidth``
    (``zeta = 1``; else ``s² + 2ζω s + ω²``) of each channel's ``ė_i = a_ii e_i + b_ii v_i``."""
    a, b = np.diag(A), np.diag(B)
    if np.any(b == 0):
        raise ConfigError(f"pid: the model's input matrix has a zero diagonal entry (channel {int(np.argmin(np.abs(b))) + 1}); "
                          "give kp, ki, kd directly")
    lead = 1.0 + b * kd
    kp = (lead * 2.0 * zeta * bandwidth + a) / b
    ki = lead * bandwidth ** 2 / b
    return kp, ki, kd


def pid(A, B, f_op, x_op, h: float, kp, ki, kd, N: float, feedforward: str = "xd_dot", anti_windup: str = "freeze",
        k_aw: float = 1.0) -> LinearLaw:
    """Per-channel PID with a filtered derivative (module docstring); ``kp``, ``ki``, ``kd`` shape (n,).

    States ``z = [∫e (n), x_f (n)]``: ``D = diag(kp + kd N)``, ``C = [diag(ki), −diag(kd N)]``,
    ``A = blockdiag(I, a I)``, ``B = [h I; (1 − a) I]``, ``a = exp(−N h)``; the integrators are
    frozen with their channel, the filter states never.
    """
    _check_aw(anti_windup, k_aw, "pid")
    n = A.shape[0]
    if not N > 0:
        raise ConfigError(f"pid: the derivative filter N must be > 0, got {N}")
    a = np.exp(-N * h)
    I = np.eye(n)
    C = np.hstack([np.diag(ki), -np.diag(kd * N)])
    K_aw = np.zeros((2 * n, n))
    if anti_windup == "back-calculation":
        K_aw[:n] = _back_calculation(np.diag(ki), h, k_aw, anti_windup)
    A_f, b0, G = _feedforward(feedforward, A, f_op, x_op, B)
    return LinearLaw(D=np.diag(kp + kd * N)[None], A=np.block([[I, np.zeros((n, n))], [np.zeros((n, n)), a * I]]),
                     B=np.vstack([h * I, (1.0 - a) * I]), C=C, K_aw=K_aw,
                     integrator_channel=np.concatenate([np.arange(n), np.full(n, -1)]), anti_windup=anti_windup,
                     feedforward=feedforward, A_f=A_f[None], b0=b0[None], G=G, s_grid=np.zeros(1), schedule_index=0,
                     h=h, name="pid")


def bandwidth_poles(n: int, bandwidth: float) -> np.ndarray:
    """``−ω (1 + 0.1 i)``, ``i = 0 … n − 1``: the poles :func:`place` uses for a bandwidth ``ω``."""
    if not bandwidth > 0:
        raise ConfigError(f"place: bandwidth must be > 0, got {bandwidth}")
    return -bandwidth * (1.0 + 0.1 * np.arange(n))


def place(A, B, f_op, x_op, h: float, poles, feedforward: str = "xd_dot", key: str = "place.poles") -> LinearLaw:
    """State feedback ``K = control.place(A, B, poles)`` (``poles`` n real values, in the left half-plane)."""
    n = A.shape[0]
    poles = np.asarray(poles, dtype=float).reshape(-1)
    if poles.size != n:
        raise ConfigError(f"{key}: expected {n} poles (one per state), got {poles.size}")
    if not np.all(np.isfinite(poles)):
        raise ConfigError(f"{key}: the poles {poles.tolist()} cannot be placed: expected finite values")
    try:
        K = np.asarray(control.place(A, B, poles), dtype=float)
        closed = np.linalg.eigvals(A - B @ K)
    except (ValueError, np.linalg.LinAlgError, ArithmeticError) as exc:
        raise ConfigError(f"{key}: the poles {poles.tolist()} cannot be placed: {str(exc).splitlines()[0]}") from None
    # an uncontrollable mode keeps its eigenvalue whatever K: the check that the poles were placed
    if not np.allclose(np.sort_complex(closed), np.sort_complex(poles.astype(complex)), rtol=1e-6, atol=1e-8):
        raise ConfigError(f"{key}: the poles {poles.tolist()} cannot be placed (got {np.round(closed, 6).tolist()})")
    A_f, b0, G = _feedforward(feedforward, A, f_op, x_op, B)
    return LinearLaw.static(K, "place", h, feedforward, A_f=A_f if feedforward == "model" else None,
                            b0=b0 if feedforward == "model" else None, G=G)


def gain_scheduled(models, grid, index: int, h: float, Q, R, feedforward: str = "xd_dot") -> LinearLaw:
    """LQR gains at each point of ``grid`` (sorted, shape (N,)) on ``models[j] = (A, B, f_op, x_op)``.

    ``D[j] = control.lqr(A_j, B_j, Q, R)``; ``A_f[j]``, ``b0[j]`` the point's affine drift model;
    ``G`` from the first point's ``B`` (the input map does not move with the schedule).
    """
    grid = np.asarray(grid, dtype=float).reshape(-1)
    if grid.size < 1 or np.any(np.diff(grid) <= 0):
        raise ConfigError(f"gain_scheduled: the grid must be increasing values, got {grid.tolist()}")
    Ds, Afs, b0s = [], [], []
    for A, B, f_op, x_op in models:
        Ds.append(design_lqr(A, B, Q, R))
        A_f, b0, G = _feedforward(feedforward, A, f_op, x_op, B)
        Afs.append(A_f)
        b0s.append(b0)
    n = Ds[0].shape[0]
    G = _feedforward(feedforward, *models[0][:1], models[0][2], models[0][3], models[0][1])[2]
    return LinearLaw(D=np.array(Ds), A=np.zeros((0, 0)), B=np.zeros((0, n)), C=np.zeros((n, 0)),
                     K_aw=np.zeros((0, n)), integrator_channel=np.zeros(0, np.int64), anti_windup="none",
                     feedforward=feedforward, A_f=np.array(Afs), b0=np.array(b0s), G=G, s_grid=grid,
                     schedule_index=index, h=h, name="gain_scheduled")
