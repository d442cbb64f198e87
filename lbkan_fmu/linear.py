"""Linear baseline (SPEC §5): linearise the plant, design an LQR gain, track with ``u = ẋd − f_lin(xd) − K e``.

Pure functions do the maths, each called once before the loop:

- :func:`linearize_nonlinear` / :func:`linearize_builtin`: ``ẋ = f(x) + u`` as a
  ``control.nlsys`` and ``control.linearize`` at ``(x_op, u_op)`` → ``(A, B, f_op)``.
  The disturbance ``d(t)`` is left out: it is what the controller does not know.
- :func:`linearize_discrete_fd`: any plant that can save and restore its state
  (an FMU with ``canGetAndSetFMUstate``), by central differences of one
  communication step → ``(Φ, Γ, c)``.
- :func:`weight_matrix`, :func:`design_lqr`, :func:`design_dlqr`,
  :func:`design_dlqr_sampled`: ``control.lqr`` / ``control.dlqr`` gains.

:class:`LinearController` is a thin shell holding the gain and the affine drift
model ``f_lin(x) = f_op + A (x − x_op)``; ``step`` does a few matrix-vector
products into preallocated buffers.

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

FEEDFORWARDS = ("xd_dot", "model")
DESIGNS = ("continuous", "discrete")


def _floats(v, name: str) -> np.ndarray:
    """A float array copy of ``v``; anything that is not numbers is a ConfigError naming ``name``."""
    try:
        return np.array(v, dtype=float, copy=True)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numbers, got {v!r}") from None


def _vector(v, n: int, name: str) -> np.ndarray:
    """``v`` as a finite float vector of shape ``(n,)``; ``None`` means zeros."""
    out = np.zeros(n) if v is None else _floats(v, name).reshape(-1)
    if out.shape != (n,) or not np.all(np.isfinite(out)):
        raise ConfigError(f"{name} must be {n} finite numbers, got {np.asarray(v).tolist()}")
    return out


def _matrix(M, shape: tuple, name: str) -> np.ndarray:
    out = _floats(M, name)
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise ConfigError(f"{name} must be a finite {shape[0]}x{shape[1]} matrix, got shape {out.shape}")
    return out


def _model(A, B, square_B: bool = False):
    """Validated ``(A, B)``: A ``(n, n)``, B ``(n, m)`` (``m = n`` when ``square_B``)."""
    n = np.shape(A)[0] if np.ndim(A) == 2 and np.shape(A)[0] > 0 else 1
    m = n if square_B or np.ndim(B) != 2 else np.shape(B)[1]
    return _matrix(A, (n, n), "A"), _matrix(B, (n, m), "B")


def _plant_label(plant) -> str:
    """``FMU <path>`` for an FMU plant (as plants.fmu.plant words it), else the plant's name or class."""
    if getattr(plant, "path", None) is not None:
        return f"FMU {plant.path}"
    name = getattr(plant, "name", None)
    return f"plant {name!r}" if isinstance(name, str) and name else f"plant {type(plant).__name__}"


def _require_state_access(plant) -> None:
    if getattr(plant, "can_get_set_state", False) is not True:
        raise ConfigError(
            f"{_plant_label(plant)} cannot be linearised: it does not support get/set FMU state "
            "(canGetAndSetFMUstate); give the model in the scenario as [controller.lqr] A = [[...]] and B = [[...]]")


# --- linearisation ---------------------------------------------------------------------------------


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
    x_op, u_op = _vector(x_op, n, "x_op"), _vector(u_op, n, "u_op")
    # np.array(...) copies: drift may return a buffer it reuses.
    sys = control.nlsys(lambda t, x, u, params: np.array(drift(x), dtype=float) + u, None,
                        states=n, inputs=n, outputs=n, name="plant")
    lin = control.linearize(sys, x_op, u_op, eps=eps)
    f_op = np.array(drift(x_op), dtype=float)
    return np.array(lin.A), np.array(lin.B), f_op


def builtin_drift(x) -> np.ndarray:
    """The paper plant's drift ``f(x)`` (shape (4,)) as a new array."""
    from plants.four_state import drift     # lazily: plants is only needed for the built-in plant

    out = np.empty(4)
    drift(np.asarray(x, dtype=float), out)
    return out


def linearize_builtin(x_op=None, u_op=None):
    """:func:`linearize_nonlinear` for the paper plant (n = 4); returns ``(A, B, f_op)``."""
    return linearize_nonlinear(builtin_drift, 4, x_op, u_op)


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
    _require_state_access(plant)
    n, m = len(plant.output_names), len(plant.input_names)
    x_op, u_op = _vector(x_op, n, "x_op"), _vector(u_op, m, "u_op")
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


# --- design ----------------------------------------------------------------------------------------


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
    arr = _floats(W, name)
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
    A, B = _model(A, B)
    Q, R = weight_matrix(Q, A.shape[0], "Q", definite=False), weight_matrix(R, B.shape[1], "R", definite=True)
    try:
        K, _, _ = fn(A, B, Q, R)
    except (ValueError, TypeError, np.linalg.LinAlgError) as exc:   # python-control's errors subclass these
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
    A, B = _model(A, B)
    n = A.shape[0]
    if not h > 0:
        raise ConfigError(f"sampling step h must be > 0, got {h}")
    sysd = control.sample_system(control.ss(A, B, np.eye(n), np.zeros((n, B.shape[1]))), h, method="zoh")
    return design_dlqr(sysd.A, sysd.B, Q, R)


# --- the controller --------------------------------------------------------------------------------


class LinearController:
    """``u = B⁺ (ẋd − f_lin(xd)) − K e`` with ``f_lin(x) = f_op + A (x − x_op)`` (SPEC §5).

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
        the identity, the plant structure ``ẋ = f + u`` of SPEC §2, for which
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

    def get_params(self) -> np.ndarray:
        return np.empty(0)

    def set_params(self, theta) -> None:
        if np.shape(theta) != (0,):
            raise ConfigError(f"{self.name}: has no parameters; expected an empty array, got shape {np.shape(theta)}")


# --- factories -------------------------------------------------------------------------------------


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
    A, B = _model(A, B, square_B=True)      # the Controller contract: as many inputs as states
    K = design_lqr(A, B, Q, R) if design == "continuous" else design_dlqr_sampled(A, B, dt, Q, R)
    return LinearController(K, feedforward, A=A, B=B, f_op=f_op, x_op=x_op)


def lqr_for_builtin(dt: float, Q, R, design: str = "continuous", feedforward: str = "xd_dot",
                    x_op=None) -> LinearController:
    """LQR controller for the paper plant linearised at ``x_op`` (default the origin) by :func:`linearize_builtin`."""
    A, B, f_op = linearize_builtin(x_op)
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
    _require_state_access(plant)
    n, m = len(plant.output_names), len(plant.input_names)
    x_op, u_op = _vector(x_op, n, "x_op"), _vector(u_op, m, "u_op")
    if m != n:
        raise ConfigError(f"{_plant_label(plant)}: the controller needs as many inputs as states, got {m} and {n}")
    t = float(getattr(plant, "t0", 0.0)) if t is None else float(t)
    Phi, Gamma, c = linearize_discrete_fd(plant, x_op, u_op, t, dt, eps)
    A, B, f_op = euler_equivalent(Phi, Gamma, c, x_op, u_op, dt)
    K = design_dlqr(Phi, Gamma, Q, R) if design == "discrete" else design_lqr(A, B, Q, R)
    return LinearController(K, feedforward, A=A, B=B, f_op=f_op, x_op=x_op)
