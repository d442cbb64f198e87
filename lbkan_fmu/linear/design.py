"""LQR gains for the linear baseline (docs/method.md §4) and the factories that make a :class:`LinearController`.

:func:`weight_matrix`, :func:`design_lqr`, :func:`design_dlqr`,
:func:`design_dlqr_sampled`: ``control.lqr`` / ``control.dlqr`` gains.  The
factories take a model: given matrices (:func:`lqr_for_model`), a drift
function (:func:`lqr_for_drift`), one step of a plant by finite differences
(:func:`lqr_for_plant_fd`), or whichever of the last two the plant provides
(:func:`lqr_for_plant`).
"""

from __future__ import annotations

import control
import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import floats, model, vector
from lbkan_fmu.linear.controller import LinearController
from lbkan_fmu.linear.linearize import (euler_equivalent, linearize_discrete_fd, linearize_nonlinear, plant_label,
                                        require_state_access, steps_its_state)

DESIGNS = ("continuous", "discrete")


def weight_matrix(W, n: int, name: str, definite: bool) -> np.ndarray:
    """An LQR weight from a scalar (``w I``), a vector (diagonal) or a full ``(n, n)`` matrix.

    Parameters
    ----------
    W : float or array_like, shape (n,) or (n, n)
    n : int
    name : str
        ``"Q"`` or ``"R"``, for the error message.
    definite : bool
        Require positive definite (R) rather than positive semi-definite (Q).

    Returns
    -------
    ndarray, shape (n, n)
    """
    arr = floats(W, name)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be a finite scalar, a vector of length {n} or a {n}x{n} matrix, "
                          f"got shape {np.shape(W)}")
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12):
        raise ConfigError(f"{name} must be symmetric")
    lam = np.linalg.eigvalsh(arr).min()
    tol = 1e-12 * max(1.0, np.abs(arr).max())
    if definite and not lam > tol:
        raise ConfigError(f"{name} must be positive definite, smallest eigenvalue {lam:g}")
    if not definite and lam < -tol:
        raise ConfigError(f"{name} must be positive semi-definite, smallest eigenvalue {lam:g}")
    return arr


def _design(fn, A, B, Q, R, what: str) -> np.ndarray:
    A, B = model(A, B)
    Q, R = weight_matrix(Q, A.shape[0], "Q", definite=False), weight_matrix(R, B.shape[1], "R", definite=True)
    try:
        K, _, _ = fn(A, B, Q, R)
    except (ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError) as exc:   # python-control's and
        # slycot's errors (SlycotArithmeticError when slycot is installed) subclass these
        raise ConfigError(f"{what} design failed (is (A, B) stabilisable?): {exc}") from None
    return np.array(K, dtype=float)


def design_lqr(A, B, Q, R) -> np.ndarray:
    """Continuous LQR gain ``K`` (shape (m, n)) by ``control.lqr``: ``u = −K x`` minimises ``∫ xᵀQx + uᵀRu``."""
    return _design(control.lqr, A, B, Q, R, "lqr")


def design_dlqr(Phi, Gamma, Q, R) -> np.ndarray:
    """Discrete LQR gain ``K`` (shape (m, n)) by ``control.dlqr`` for ``x_{k+1} = Φ x_k + Γ u_k``."""
    return _design(control.dlqr, Phi, Gamma, Q, R, "dlqr")


def design_dlqr_sampled(A, B, h: float, Q, R) -> np.ndarray:
    """Discrete LQR gain for a continuous model sampled with zero-order hold (``control.sample_system``)."""
    A, B = model(A, B)
    n = A.shape[0]
    if not h > 0:
        raise ConfigError(f"sampling step h must be > 0, got {h}")
    sysd = control.sample_system(control.ss(A, B, np.eye(n), np.zeros((n, B.shape[1]))), h, method="zoh")
    return design_dlqr(sysd.A, sysd.B, Q, R)



def lqr_for_model(A, B, dt: float, Q, R, design: str = "continuous", feedforward: str = "xd_dot",
                  f_op=None, x_op=None) -> LinearController:
    """LQR controller for a continuous model ``ẋ ≈ f_op + A (x − x_op) + B u`` (A, B shape (n, n)).

    ``design="continuous"``: ``control.lqr(A, B)``; ``"discrete"``: ``control.dlqr``
    of the model sampled with zero-order hold at the control step ``dt``.
    """
    if design not in DESIGNS:
        raise ConfigError(f"lqr design must be one of {list(DESIGNS)}, got {design!r}")
    if not dt > 0:
        raise ConfigError(f"control step dt must be > 0, got {dt}")
    A, B = model(A, B, square_B=True)      # the Controller contract: as many inputs as states
    K = design_lqr(A, B, Q, R) if design == "continuous" else design_dlqr_sampled(A, B, dt, Q, R)
    return LinearController(K, feedforward, A=A, B=B, f_op=f_op, x_op=x_op, dt=dt)


def lqr_for_drift(drift, n: int, dt: float, Q, R, design: str = "continuous", feedforward: str = "xd_dot",
                  x_op=None) -> LinearController:
    """LQR controller for ``ẋ = f(x) + u`` linearised at ``x_op`` (default the origin) by :func:`linearize_nonlinear`.

    ``drift(x) -> f(x)``, shapes ``(n,) -> (n,)``: the plant's drift function.
    """
    A, B, f_op = linearize_nonlinear(drift, n, x_op)
    return lqr_for_model(A, B, dt, Q, R, design, feedforward, f_op=f_op, x_op=x_op)


def lqr_for_plant_fd(plant, dt: float, Q, R, design: str = "discrete", feedforward: str = "xd_dot",
                     x_op=None, u_op=None, t: float | None = None, eps: float = 1e-6) -> LinearController:
    """LQR controller from :func:`linearize_discrete_fd` of one step ``dt`` of ``plant`` at ``(x_op, u_op)``.

    ``design="discrete"``: ``control.dlqr(Φ, Γ)``; ``"continuous"``: ``control.lqr`` of the
    Euler equivalent.  The feedforward uses the Euler equivalent (module notes).
    ``t`` defaults to the plant's start time ``plant.t0`` (FMU plants), else 0.
    """
    if design not in DESIGNS:
        raise ConfigError(f"lqr design must be one of {list(DESIGNS)}, got {design!r}")
    require_state_access(plant)
    n, m = len(plant.output_names), len(plant.input_names)
    x_op, u_op = vector(x_op, n, "x_op"), vector(u_op, m, "u_op")
    if m != n:
        raise ConfigError(f"{plant_label(plant)}: the controller needs as many inputs as states, got {m} and {n}")
    t = float(getattr(plant, "t0", 0.0)) if t is None else float(t)
    Phi, Gamma, c = linearize_discrete_fd(plant, x_op, u_op, t, dt, eps)
    A, B, f_op = euler_equivalent(Phi, Gamma, c, x_op, u_op, dt)
    K = design_dlqr(Phi, Gamma, Q, R) if design == "discrete" else design_lqr(A, B, Q, R)
    return LinearController(K, feedforward, A=A, B=B, f_op=f_op, x_op=x_op, dt=dt)


def lqr_for_plant(plant, dt: float, Q, R, design: str, feedforward: str = "xd_dot", x_op=None) -> LinearController:
    """LQR controller for the model ``plant`` provides: :func:`lqr_for_plant_fd` of one step when it
    declares save/restore of its state (:func:`steps_its_state`), else :func:`lqr_for_drift` of its drift
    function ``plant.drift`` (n = its number of outputs)."""
    if steps_its_state(plant):
        return lqr_for_plant_fd(plant, dt, Q, R, design, feedforward, x_op)
    return lqr_for_drift(plant.drift, len(plant.output_names), dt, Q, R, design, feedforward, x_op)
