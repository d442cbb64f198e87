"""The linear baseline's controller (docs/method.md §4): ``u = B⁺ (ẋd − f_lin(xd)) − K e``.

A thin shell holding the gain and the affine drift model
``f_lin(x) = f_op + A (x − x_op)``; ``step`` does a few matrix-vector products
into preallocated buffers.  The gain and the model come from
:mod:`lbkan_fmu.linear.design`.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import matrix as _matrix, vector as _vector
from lbkan_fmu.protocol import Sample

FEEDFORWARDS = ("xd_dot", "model")


class LinearController:
    """``u = B⁺ (ẋd − f_lin(xd)) − K e`` with ``f_lin(x) = f_op + A (x − x_op)`` (docs/method.md §4).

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

    Notes
    -----
    No adapted parameters: ``get_params()`` is empty and ``set_params`` accepts
    only an empty array.  ``step`` allocates nothing.
    """

    def __init__(self, K, feedforward: str = "xd_dot", A=None, B=None, f_op=None, x_op=None, name: str = "lqr"):
        n = np.shape(K)[0] if np.ndim(K) == 2 and np.shape(K)[0] > 0 else 1
        self._K = _matrix(K, (n, n), "K")
        if feedforward not in FEEDFORWARDS:
            raise ConfigError(f"lqr feedforward must be one of {list(FEEDFORWARDS)}, got {feedforward!r}")
        self.name, self.n, self.feedforward = name, int(n), feedforward
        self.theta_norm = 0.0
        self._use_model = feedforward == "model"
        if self._use_model:
            if A is None:
                raise ConfigError('lqr feedforward "model" needs the drift Jacobian A')
            self._A = _matrix(A, (n, n), "A")
            x_op = _vector(x_op, n, "x_op")
            # f_lin(x) = b0 + A x with b0 = f_op − A x_op: one product per evaluation.
            self._b0 = _vector(f_op, n, "f_op") - self._A @ x_op
            B = np.eye(n) if B is None else _matrix(B, (n, n), "B")
            self._G = None if np.array_equal(B, np.eye(n)) else np.linalg.pinv(B)
        self._e, self._Ke, self._w = np.empty(n), np.empty(n), np.empty(n)
        self._u, self._phi = np.empty(n), np.zeros(n)
        self._ready = self._stepped = False

    @property
    def K(self) -> np.ndarray:
        """The feedback gain, shape (n, n) (a copy)."""
        return self._K.copy()

    def reset(self, theta0=None) -> None:
        if theta0 is not None:
            self.set_params(theta0)
        self._ready, self._stepped = True, False

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        e, Ke, w, u = self._e, self._Ke, self._w, self._u
        np.subtract(x, xd, out=e)
        np.dot(self._K, e, out=Ke)
        if self._use_model:
            np.dot(self._A, xd, out=w)                  # w = ẋd − f_lin(xd)
            np.add(w, self._b0, out=w)
            np.subtract(xd_dot, w, out=w)
            if self._G is not None:
                np.dot(self._G, w, out=u)
                np.subtract(u, Ke, out=u)
            else:
                np.subtract(w, Ke, out=u)
            np.dot(self._A, x, out=self._phi)           # Φ̂ = f_lin(x), the model of the drift
            np.add(self._phi, self._b0, out=self._phi)
        else:
            np.subtract(xd_dot, Ke, out=u)
        self._stepped = True
        return u

    @property
    def phi_hat(self):
        return self._phi if self._ready and self._stepped else None

    @property
    def sample(self) -> Sample:
        return Sample.estimate_only(self.phi_hat)

    def get_params(self) -> np.ndarray:
        return np.empty(0)

    def set_params(self, theta) -> None:
        if np.shape(theta) != (0,):
            raise ConfigError(f"{self.name}: has no parameters; expected an empty array, got shape {np.shape(theta)}")

