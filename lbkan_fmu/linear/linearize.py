"""Linearisation of a plant's model for the linear baseline (docs/method.md §4), each call made once before the loop.

Two models, whichever the plant provides:

- a **drift function** ``f(x)`` (a plant that knows its drift analytically, the
  built-in one): :func:`linearize_nonlinear` makes ``ẋ = f(x) + u`` a
  ``control.nlsys`` and calls ``control.linearize`` at ``(x_op, u_op)`` →
  ``(A, B, f_op)``.  The disturbance ``d(t)`` is left out: it is what the
  controller does not know.
- **one communication step** of a plant that can save and restore its state
  (an FMU with ``canGetAndSetFMUstate``): :func:`linearize_discrete_fd`, central
  differences → ``(Φ, Γ, c)``.

Feedforward for a discrete model.  The controller's feedforward always uses a
*continuous* affine model.  For ``(Φ, Γ, c)`` from finite differences we take its
forward-Euler equivalent (:func:`euler_equivalent`),
``A = (Φ − I)/h``, ``B = Γ/h``, ``f_op = (c − x_op)/h − B u_op``.  Then
``u_ff = B⁺ (ẋd − f_lin(xd))`` equals ``u_op + Γ⁻¹ (xd + h ẋd − c − Φ (xd − x_op))``:
the input that makes the discrete model step from ``xd`` to ``xd + h ẋd``, the
first-order prediction of ``xd(t + h)`` (the contract gives ``ẋd``, not
``xd(t + h)``).  So the error obeys ``e_{k+1} ≈ (Φ − Γ K) e_k``, the closed loop
``dlqr`` designed, with no matrix logarithm (whose principal branch need not
exist for a large step) — at the price of an ``O(h)`` bias in ``f_lin``
(``f_lin(x_op) = f(x_op) + (h/2) A ẋ_op + …``), negligible at the paper's
``h = 1e-3``.  A disturbance inside the plant cannot be told apart from the
drift by finite differences: ``h·d(t)`` ends up in ``c`` and so in ``f_op``.
"""

from __future__ import annotations

import control
import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import vector


def steps_its_state(plant) -> bool:
    """Whether ``plant`` declares save/restore of its state (``can_get_set_state``, True or False):
    its model is then one step, linearised by finite differences, else its drift function."""
    return getattr(plant, "can_get_set_state", None) is not None


def plant_label(plant) -> str:
    """``FMU <path>`` for an FMU plant (as plants.fmu.plant words it), else the plant's name or class."""
    if getattr(plant, "path", None) is not None:
        return f"FMU {plant.path}"
    name = getattr(plant, "name", None)
    return f"plant {name!r}" if isinstance(name, str) and name else f"plant {type(plant).__name__}"


def require_state_access(plant) -> None:
    """A ConfigError naming the plant unless it can save and restore its state."""
    if getattr(plant, "can_get_set_state", False) is not True:
        raise ConfigError(
            f"{plant_label(plant)} cannot be linearised: it does not support get/set FMU state "
            "(canGetAndSetFMUstate); give the model in the scenario as [controller.lqr] A = [[...]] and B = [[...]]")


def linearize_nonlinear(drift, n: int, x_op=None, u_op=None, eps: float = 1e-7):
    """Linearise ``ẋ = f(x) + u`` at ``(x_op, u_op)`` with ``control.linearize``.

    Parameters
    ----------
    drift : callable
        ``drift(x) -> f(x)``, shapes ``(n,) -> (n,)``.
    n : int
        State (and input) dimension.
    x_op, u_op : array_like, shape (n,), optional
        Operating point, default the origin and ``u = 0``; need not be an equilibrium.
    eps : float
        Step of ``control.linearize``'s forward differences.

    Returns
    -------
    A : ndarray, shape (n, n)
        ``∂f/∂x`` at ``x_op``.
    B : ndarray, shape (n, n)
        ``∂(f + u)/∂u`` (the identity, up to rounding).
    f_op : ndarray, shape (n,)
        ``f(x_op)``, the drift at the operating point.
    """
    x_op, u_op = vector(x_op, n, "x_op"), vector(u_op, n, "u_op")
    # np.array(...) copies: drift may return a buffer it reuses.
    sys = control.nlsys(lambda t, x, u, params: np.array(drift(x), dtype=float) + u, None,
                        states=n, inputs=n, outputs=n, name="plant")
    lin = control.linearize(sys, x_op, u_op, eps=eps)
    f_op = np.array(drift(x_op), dtype=float)
    return np.array(lin.A), np.array(lin.B), f_op

def linearize_discrete_fd(plant, x_op, u_op, t: float, h: float, eps: float = 1e-6):
    """Linearise one communication step of ``plant`` by central finite differences.

    ``x_{k+1} ≈ c + Φ (x − x_op) + Γ (u − u_op)`` for a step ``plant.step(t, h, u)``
    from state ``x``.  A state perturbation resets the plant to ``x_op ± δ_i e_i``
    (``reset(x0)``: the states are start values); an input perturbation restores
    the state saved at ``x_op`` (``set_state``) and steps with ``u_op ± δ_j e_j``.
    ``δ_i = eps · max(1, |x_op,i|)`` (likewise for ``u``).  The plant's state at the
    call is saved first and restored on return (if the plant was not live yet,
    ``get_state`` raising ``RuntimeError``, it is left reset to its default
    initial condition); every saved state is freed.

    Parameters
    ----------
    plant
        A plant (``reset``, ``step``, ``input_names``, ``output_names``) with
        ``can_get_set_state`` (True), ``get_state() -> token``,
        ``set_state(token)``, ``free_state(token)``.
    x_op : array_like, shape (n_outputs,)
    u_op : array_like, shape (n_inputs,)
    t : float
        Start time of the step: the time the plant is at after ``reset``
        (usually the scenario's start time).  A disturbance ``d(t)`` inside the
        plant cannot be separated and ends up in ``c``.
    h : float
        Communication step.
    eps : float
        Relative perturbation.

    Returns
    -------
    Phi : ndarray, shape (n_outputs, n_outputs)
    Gamma : ndarray, shape (n_outputs, n_inputs)
    c : ndarray, shape (n_outputs,)
        The state after one unperturbed step from ``(x_op, u_op)``.

    Raises
    ------
    ConfigError
        The plant cannot get/set its state, or bad ``x_op``, ``u_op``, ``h``, ``eps``.
    """
    require_state_access(plant)
    n, m = len(plant.output_names), len(plant.input_names)
    x_op, u_op = vector(x_op, n, "x_op"), vector(u_op, m, "u_op")
    if not (h > 0 and eps > 0):
        raise ConfigError(f"linearisation needs h > 0 and eps > 0, got h={h}, eps={eps}")
    dx = eps * np.maximum(1.0, np.abs(x_op))
    du = eps * np.maximum(1.0, np.abs(u_op))
    def step_from(u):
        return np.array(plant.step(t, h, u), dtype=float)        # a copy: step may reuse its buffer

    tokens = []
    try:
        saved = plant.get_state()
        tokens.append(saved)
    except RuntimeError:                                       # not live yet: nothing to restore
        saved = None
    try:
        Phi = np.empty((n, n))
        for i in range(n):
            e = np.zeros(n)
            e[i] = dx[i]
            plant.reset(x_op + e)
            plus = step_from(u_op)
            plant.reset(x_op - e)
            Phi[:, i] = (plus - step_from(u_op)) / (2 * dx[i])
        plant.reset(x_op)
        at_op = plant.get_state()
        tokens.append(at_op)
        c = step_from(u_op)
        Gamma = np.empty((n, m))
        for j in range(m):
            e = np.zeros(m)
            e[j] = du[j]
            plant.set_state(at_op)
            plus = step_from(u_op + e)
            plant.set_state(at_op)
            Gamma[:, j] = (plus - step_from(u_op - e)) / (2 * du[j])
    finally:
        try:
            if saved is not None:
                plant.set_state(saved)
            else:
                plant.reset()
        finally:
            for token in tokens:
                plant.free_state(token)
    return Phi, Gamma, c


def euler_equivalent(Phi, Gamma, c, x_op, u_op, h: float):
    """The forward-Euler continuous equivalent of a discrete affine model (see the module notes).

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, m)
    c : ndarray, shape (n,)
    x_op : ndarray, shape (n,)
    u_op : ndarray, shape (m,)
    h : float

    Returns
    -------
    A : ndarray, shape (n, n)
        ``(Φ − I)/h``.
    B : ndarray, shape (n, m)
        ``Γ/h``.
    f_op : ndarray, shape (n,)
        ``(c − x_op)/h − B u_op``, so that ``ẋ ≈ f_op + A (x − x_op) + B u``.
    """
    Phi, Gamma = np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)
    A = (Phi - np.eye(Phi.shape[0])) / h
    B = Gamma / h
    return A, B, (np.asarray(c, dtype=float) - x_op) / h - B @ u_op
