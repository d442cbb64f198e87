"""The linear baseline's controller (docs/method.md §4): ``u = B⁺ (ẋd − f_lin(xd)) − K e``.

The gain and the affine drift model ``f_lin(x) = f_op + A (x − x_op)`` as a static
:class:`~lbkan_fmu.linear.form.LinearLaw`; the gain and the model come from
:mod:`lbkan_fmu.linear.design`.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import matrix as _matrix, vector as _vector
from lbkan_fmu.linear.form import FEEDFORWARDS, LinearLaw
from lbkan_fmu.linear.shell import LawController


class LinearController(LawController):
    """``u = B⁺ (ẋd − f_lin(xd)) − K e`` with ``f_lin(x) = f_op + A (x − x_op)`` (docs/method.md §4).

    The LQR as a static :class:`~lbkan_fmu.linear.form.LinearLaw` (``LinearLaw.static``), stepped by
    :class:`~lbkan_fmu.linear.shell.LawController` (and by the compiled loops through its kernel).

    Parameters
    ----------
    K : array_like, shape (n, n)
        State-feedback gain (from :func:`design_lqr` etc.).
    feedforward : {"xd_dot", "model"}
        ``"xd_dot"``: ``u = ẋd − K e``, no drift model, ``phi_hat = 0``.
        ``"model"``: cancel the linearised drift at ``xd``; ``phi_hat = f_lin(x)``.
    A : array_like, shape (n, n), optional
        Drift Jacobian (required for ``"model"``).
    B : array_like, shape (n, n), optional
        Input matrix; the feedforward goes through its pseudo-inverse (default
        the identity, the plant structure ``ẋ = f + u`` of docs/method.md §1, for which
        this is exactly ``u = ẋd − f_lin(xd) − K e``).
    f_op, x_op : array_like, shape (n,), optional
        Drift and state at the operating point (default zeros).
    name : str
    dt : float
        The control step the law is for (a static law does not depend on it).

    Attributes
    ----------
    design_model : tuple of ndarray (A, B), each shape (n, n), or None
        The continuous model the gain was designed on (the margins are computed on it); ``None``
        when only ``K`` was given.

    Notes
    -----
    No adapted parameters: ``get_params()`` is empty and ``set_params`` accepts
    only an empty array.
    """

    def __init__(self, K, feedforward: str = "xd_dot", A=None, B=None, f_op=None, x_op=None, name: str = "lqr",
                 dt: float = 1.0):
        n = np.shape(K)[0] if np.ndim(K) == 2 and np.shape(K)[0] > 0 else 1
        K = _matrix(K, (n, n), "K")
        if feedforward not in FEEDFORWARDS:
            raise ConfigError(f"lqr feedforward must be one of {list(FEEDFORWARDS)}, got {feedforward!r}")
        self.feedforward = feedforward
        A_f = b0 = G = None
        if feedforward == "model":
            if A is None:
                raise ConfigError('lqr feedforward "model" needs the drift Jacobian A')
            A_f = _matrix(A, (n, n), "A")
            x_op = _vector(x_op, n, "x_op")
            # f_lin(x) = b0 + A x with b0 = f_op − A x_op: one product per evaluation.
            b0 = _vector(f_op, n, "f_op") - A_f @ x_op
            B = np.eye(n) if B is None else _matrix(B, (n, n), "B")
            G = np.eye(n) if np.array_equal(B, np.eye(n)) else np.linalg.pinv(B)
        super().__init__(LinearLaw.static(K, name, dt, feedforward, A_f=A_f, b0=b0, G=G))
        # The model the gain was designed on, kept so the margins need no second linearisation.
        self.design_model = None if A is None else (np.asarray(A, float),
                                                     np.eye(n) if B is None else np.asarray(B, float))

    @property
    def K(self) -> np.ndarray:
        """The feedback gain, shape (n, n) (a copy)."""
        return self.law.D[0].copy()
