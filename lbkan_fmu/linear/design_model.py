"""The continuous model a linear design starts from, whichever the plant provides (one helper for every kind).

:func:`model_for_plant` is what the LQR's factories do (:mod:`lbkan_fmu.linear.design`): a plant
that saves and restores its state (an FMU) is linearised by finite differences of one step and
taken as its forward-Euler equivalent; any other by ``control.linearize`` of its drift function.
"""

from __future__ import annotations

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import vector
from lbkan_fmu.linear.linearize import (euler_equivalent, linearize_discrete_fd, linearize_nonlinear, plant_label,
                                        require_state_access, steps_its_state)


def model_for_plant(plant, dt: float, x_op=None, eps: float = 1e-6):
    """``(A, B, f_op, x_op)``: ``ẋ ≈ f_op + A (x − x_op) + B v`` at ``x_op`` (default the origin).

    Parameters
    ----------
    plant : object
        A plant (seen through its input map when it has one); ``drift`` or save/restore of its state.
    dt : float
        The control step (the finite-difference model's step).
    x_op : array_like, shape (n,), optional

    Returns
    -------
    A, B : ndarray, shape (n, n)
    f_op, x_op : ndarray, shape (n,)
    """
    n = len(plant.output_names)
    x_op = vector(x_op, n, "x_op")
    if steps_its_state(plant):
        require_state_access(plant)
        m = len(plant.input_names)
        if m != n:
            raise ConfigError(f"{plant_label(plant)}: the controller needs as many inputs as states, got {m} and {n}")
        u_op = np.zeros(m)
        t = float(getattr(plant, "t0", 0.0))
        Phi, Gamma, c = linearize_discrete_fd(plant, x_op, u_op, t, dt, eps)
        A, B, f_op = euler_equivalent(Phi, Gamma, c, x_op, u_op, dt)
    else:
        A, _, f_op = linearize_nonlinear(plant.drift, n, x_op)
        B = np.eye(n)           # ∂(f + v)/∂v is the identity by structure (control.linearize's is, to rounding)
    return np.asarray(A, float), np.asarray(B, float), np.asarray(f_op, float), x_op
