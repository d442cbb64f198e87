"""References for the linear-baseline tests: the analytic Jacobian, the paper drift, plants with state save/restore."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from lbkan_fmu.linear import linearize_nonlinear, lqr_for_plant
from plants.four_state import FourStatePlant


H = 1e-3
X_NAMES, U_NAMES = ("x1", "x2", "x3", "x4"), ("u1", "u2", "u3", "u4")


def jacobian(x):
    """The analytic Jacobian of the paper drift f (SPEC §2), written out independently."""
    x1, x2, x3, x4 = x
    pi = np.pi
    s2 = 1.0 / np.cosh(x1 + np.sin(pi * x2)) ** 2
    E = np.exp(-(x2 ** 2 + x3 ** 2))
    c14, s23 = np.cos(pi * (x1 + x4)), np.sin(pi * (x3 + x2))
    sg = 1.0 / (1.0 + np.exp(-(x1 - x2)))
    return np.array([
        [4 * s2, 4 * s2 * pi * np.cos(pi * x2), 0.0, 0.0],
        [0.0, -10 * x2 * E, -10 * x3 * E, 0.0],
        [3 * pi * c14, -2 * pi * s23, -2 * pi * s23, 3 * pi * c14],
        [4 * sg * (1 - sg), -4 * sg * (1 - sg), 0.0, 2 * np.cos(2 * x4)],
    ])


def builtin_drift(x):
    """The paper plant's drift f(x), shape (4,), as the built-in plant gives it."""
    return FourStatePlant().drift(x)


def linearize_builtin(x_op=None, u_op=None):
    return linearize_nonlinear(builtin_drift, 4, x_op, u_op)


def lqr_for_builtin(dt, Q, R, design="continuous", feedforward="xd_dot", x_op=None):
    """The LQR of the built-in plant, from the model it provides (its drift function)."""
    return lqr_for_plant(FourStatePlant(), dt, Q, R, design, feedforward, x_op)


def expm_step(A, B, h):
    """``(Φ, Γ)`` of the zero-order-hold discretisation: blocks of expm([[A, B], [0, 0]] h)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * h)
    return E[:n, :n], E[:n, n:]


class StatefulPlant:
    """A plant offering the FMU get/set-state capability; tokens are copies of the state.

    Wraps ``inner`` (a plant with ``_x`` as its whole state).  Live tokens are
    tracked so that tests can check every saved state is freed.
    """

    can_get_set_state = True
    name = "mock"

    def __init__(self, inner):
        self.inner = inner
        self.input_names, self.output_names = inner.input_names, inner.output_names
        self.live_tokens = set()

    def reset(self, x0=None):
        return self.inner.reset(x0)

    def step(self, t, h, u):
        return self.inner.step(t, h, u)

    def drift(self, y):
        return self.inner.drift(y)

    def close(self):
        self.inner.close()

    def get_state(self):
        token = ("state", self.inner._x.copy())
        self.live_tokens.add(id(token))
        return token

    def set_state(self, token):
        assert id(token) in self.live_tokens, "set_state with a freed token"
        self.inner._x[:] = token[1]

    def free_state(self, token):
        self.live_tokens.remove(id(token))


class ExactAffinePlant:
    """``ẋ = A x + B u + g`` stepped exactly (u held): the FD linearisation must recover it."""

    def __init__(self, A, B, g):
        self.A, self.B, self.g = A, B, g
        n = A.shape[0]
        self.input_names = tuple(f"u{i}" for i in range(B.shape[1]))
        self.output_names = tuple(f"x{i}" for i in range(n))
        self._x = np.zeros(n)

    def reset(self, x0=None):
        self._x[:] = 0.0 if x0 is None else x0
        return self._x.copy()

    def step(self, t, h, u):
        n, m = self.B.shape
        M = np.zeros((n + m + 1, n + m + 1))
        M[:n, :n], M[:n, n:n + m], M[:n, -1] = self.A, self.B, self.g
        self._x[:] = (scipy.linalg.expm(M * h) @ np.concatenate([self._x, u, [1.0]]))[:n]
        return self._x

    def drift(self, y):
        return self.A @ y + self.g

    def close(self):
        pass


# --- linearisation ---------------------------------------------------------------------------------
