"""Mixed-sensitivity H∞ design (``control.mixsyn``, slycot) on the plant's linearisation, as a :class:`LinearLaw`.

The plant as every controller sees it, ``ẋ = A x + B v`` with the state measured (``G(s) = (sI − A)⁻¹B``,
n outputs, n inputs), and the loop ``v = K(s)(xd − x) = −K(s) e``.  ``mixsyn(G, W1, W2)`` minimises
``‖[W1 S; W2 K S]‖∞`` (``S = (I + G K)⁻¹``) with the weights, the same on every channel,

    W1(s) = (s/M + ω_b) / (s + ω_b·a) · I      (performance: |S| ≤ |1/W1|, i.e. below ω_b·a/ω_b = a at
                                                 low frequency, rising through ω_b, at most M above it)
    W2    = ε_u · I                             (control effort, the constant ``effort``)

``ω_b`` = ``bandwidth`` (rad/s), ``M`` = ``margin`` (the peak of |S| allowed: a loop with ``‖S‖∞ ≤ M``
has a gain margin of at least ``M/(M − 1)`` and a phase margin of at least ``2 arcsin(1/(2M))``), and
``a`` = :data:`STEADY` (the steady-state error allowed, 10⁻³).  No ``W3``: ``G`` is strictly proper and
``W2`` makes ``D12`` full rank.

Poles on the imaginary axis (the paper plant's linearisation at the origin: 0, 0, 2, 4) violate the
synthesis' assumptions, so the design is made on ``A − εI`` (``shift`` = ε, default 0.01) and refused
unless the controller stabilises the *unshifted* linearisation, both in continuous time and sampled
(the plant by zero-order hold at ``h``, the controller as stepped).

The controller's modes faster than ``100/h`` are first residualised (:func:`residualize`: their DC
gain moves into ``D``), then it is discretised by zero-order hold at the control step ``h`` (``control.c2d(K, h,
"zoh")``: exact for ``e`` held over the step, and its very fast poles, which H∞ controllers often have,
map to ``e^{λh} ≈ 0`` instead of Tustin's ``≈ −1``).  With ``K_d = (A_k, B_k, C_k, D_k)`` acting on
``xd − x`` and ``z = −z_k``, the law is :class:`LinearLaw` ``v = ff − (D_k e + C_k z)``,
``z ← A_k z + B_k e``.
"""

from __future__ import annotations

import importlib
import warnings

import numpy as np

from lbkan_fmu.errors import ConfigError
from lbkan_fmu.linear.checks import model, vector
from lbkan_fmu.linear.form import FEEDFORWARDS, LinearLaw
from lbkan_fmu.linear.linearize import (euler_equivalent, linearize_discrete_fd, linearize_nonlinear, plant_label,
                                        steps_its_state)

#: ``a`` of ``W1``: the low-frequency bound of |S|, the steady-state error allowed.
STEADY = 1e-3
#: The controller's modes faster than ``FAST / h`` are residualised before it is discretised
#: (:func:`residualize`): ``e^{λh} < e^{−100}``, nothing a step ``h`` can resolve.
FAST = 100.0


def require_slycot() -> None:
    """A one-line ConfigError unless slycot (the SLICOT routines ``mixsyn`` calls) can be imported."""
    try:
        importlib.import_module("slycot")
    except ImportError:
        raise ConfigError("hinf needs slycot (the SLICOT routines of control.mixsyn), which is not installed: "
                          "pip install 'lbkan-fmu[robust]'") from None


def weights(n: int, bandwidth: float, margin: float, effort: float):
    """``(W1, W2)`` of the module docstring for ``n`` channels, as ``control.StateSpace``."""
    import control

    if not (bandwidth > 0 and margin > 1 and effort > 0):
        raise ConfigError(f"hinf: expected bandwidth > 0, margin > 1 and effort > 0, got {bandwidth}, {margin}, "
                          f"{effort}")
    w1 = control.ss(control.tf([1.0 / margin, bandwidth], [1.0, bandwidth * STEADY]))
    W1 = control.append(*[w1] * n)
    return W1, control.ss([], [], [], effort * np.eye(n))


def residualize(K, limit: float):
    """``K`` with its modes faster than ``limit`` (|λ| > limit, rad/s) residualised: their DC gain moved into ``D``.

    Singular perturbation: with ``K.A`` brought to real Schur form with the slow eigenvalues first and
    the coupling removed (a Sylvester equation), the fast part ``ż_f = A_f z_f + B_f e`` is set to its
    steady state ``z_f = −A_f⁻¹ B_f e``, so ``D ← D − C_f A_f⁻¹ B_f``.  H∞ controllers often have a mode
    at 10⁸-10¹⁰ rad/s (the entries of ``C`` as large), which no step ``h`` resolves and which makes every
    later eigenvalue computation lose digits.

    Parameters
    ----------
    K : control.StateSpace (continuous)
    limit : float

    Returns
    -------
    control.StateSpace
    """
    import control
    from scipy.linalg import schur, solve_sylvester

    A, B, C, D = (np.asarray(M, dtype=float) for M in (K.A, K.B, K.C, K.D))
    T, Z, slow = schur(A, output="real", sort=lambda re, im: np.hypot(re, im) <= limit)
    if slow == A.shape[0]:
        return K
    T11, T12, T22 = T[:slow, :slow], T[:slow, slow:], T[slow:, slow:]
    X = solve_sylvester(T11, -T22, -T12)            # T11 X − X T22 = −T12: [[I, X], [0, I]] decouples
    Bt, Ct = Z.T @ B, C @ Z
    B1, B2 = Bt[:slow] - X @ Bt[slow:], Bt[slow:]
    C1, C2 = Ct[:, :slow], Ct[:, :slow] @ X + Ct[:, slow:]
    D = D - C2 @ np.linalg.solve(T22, B2)
    return control.ss(T11, B1, C1, D)


def _closed_loop_poles(G, K):
    """Poles of ``G`` under ``v = K(xd − x)`` (negative feedback, python-control's convention)."""
    import control

    return np.linalg.eigvals(control.feedback(G * K, np.eye(G.noutputs)).A)


def design_hinf(A, B, bandwidth: float, margin: float, effort: float, shift: float = 0.01, fast: float | None = None):
    """The continuous H∞ controller ``K(s)`` (``control.StateSpace``, input ``xd − x``) for ``ẋ = A x + B v``.

    Parameters
    ----------
    A, B : array_like, shape (n, n)
    bandwidth, margin, effort : float
        :func:`weights`.
    shift : float
        ε of the design on ``A − εI`` (module docstring).
    fast : float, optional
        Residualise the controller's modes faster than this (rad/s, :func:`residualize`) before the
        stability check.

    Raises
    ------
    ConfigError
        slycot missing, no solution, or a controller that does not stabilise the unshifted ``A``.
    """
    import control

    require_slycot()
    A, B = model(A, B, square_B=True)
    n = A.shape[0]
    if not shift >= 0:
        raise ConfigError(f"hinf: shift must be >= 0, got {shift}")
    W1, W2 = weights(n, bandwidth, margin, effort)
    G_shift = control.ss(A - shift * np.eye(n), B, np.eye(n), np.zeros((n, n)))
    try:
        with warnings.catch_warnings():
            # python-control's augw builds the generalised plant with its own deprecated connect(): its
            # FutureWarning is about python-control's code, not the user's scenario.
            warnings.filterwarnings("ignore", message="connect\\(\\) is deprecated", category=FutureWarning)
            K, _, (gamma, _) = control.mixsyn(G_shift, W1, W2, None)
    except Exception as exc:            # slycot's SlycotArithmeticError / ValueError: no admissible solution
        # slycot's messages span lines (a matrix drawn in ASCII): one line of its words.
        words = " ".join(w for w in str(exc).replace("::", " ").split() if w not in ("|",)) or type(exc).__name__
        raise ConfigError(f"hinf: mixsyn found no stabilising solution for bandwidth {bandwidth:g}, margin "
                          f"{margin:g}, shift {shift:g} (slycot: {words})") from None
    if fast is not None:
        K = residualize(K, fast)
    poles = _closed_loop_poles(control.ss(A, B, np.eye(n), np.zeros((n, n))), K)
    worst = float(np.max(poles.real))
    if not worst < 0:
        raise ConfigError(f"hinf: the controller designed on A - {shift:g} I does not stabilise the unshifted "
                          f"linearisation (closed-loop pole with real part {worst:.4g}); try another shift or "
                          f"bandwidth")
    return K, float(gamma)


def hinf_law(A, B, h: float, bandwidth: float = 10.0, margin: float = 2.0, effort: float = 0.1,
             shift: float = 0.01, feedforward: str = "xd_dot", f_op=None, x_op=None, name: str = "hinf") -> LinearLaw:
    """:func:`design_hinf` discretised by zero-order hold at ``h``, as the :class:`LinearLaw` the loop steps.

    ``feedforward = "model"`` cancels ``f_lin(x) = f_op + A (x − x_op)`` at ``xd`` (as the LQR's); the
    sampled loop (plant by ZOH at ``h``) must be stable too.
    """
    import control

    if feedforward not in FEEDFORWARDS:
        raise ConfigError(f"hinf: feedforward must be one of {list(FEEDFORWARDS)}, got {feedforward!r}")
    if not h > 0:
        raise ConfigError(f"hinf: the control step h must be > 0, got {h}")
    A, B = model(A, B, square_B=True)
    n = A.shape[0]
    K, _ = design_hinf(A, B, bandwidth, margin, effort, shift, fast=FAST / h)
    Kd = control.c2d(K, h, "zoh")
    Gd = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, n))), h, "zoh")
    worst = float(np.max(np.abs(_closed_loop_poles(Gd, Kd))))
    if not worst < 1:
        raise ConfigError(f"hinf: the controller sampled at h = {h:g} s does not stabilise the sampled "
                          f"linearisation (closed-loop eigenvalue of modulus {worst:.6g}); take a smaller step "
                          f"or bandwidth")
    A_f = b0 = None
    if feedforward == "model":
        x_op, f_op = vector(x_op, n, "x_op"), vector(f_op, n, "f_op")
        A_f, b0 = A, f_op - A @ x_op
    zeros = np.zeros((n, n))
    return LinearLaw(D=np.asarray(Kd.D, dtype=float)[None], A=np.asarray(Kd.A, dtype=float),
                     B=np.asarray(Kd.B, dtype=float), C=np.asarray(Kd.C, dtype=float),
                     K_aw=np.zeros((Kd.nstates, n)), integrator_channel=np.full(Kd.nstates, -1), anti_windup="none",
                     feedforward=feedforward, A_f=(zeros if A_f is None else A_f)[None],
                     b0=(np.zeros(n) if b0 is None else b0)[None], G=np.linalg.pinv(B), s_grid=np.zeros(1),
                     schedule_index=0, h=float(h), name=name)


def hinf_for_plant(plant, h: float, x_op=None, **design) -> LinearLaw:
    """:func:`hinf_law` on the model ``plant`` provides (as the LQR's ``lqr_for_plant``): the Euler
    equivalent of finite differences of one step when it can save and restore its state, else
    ``control.linearize`` of its drift function; ``design``: :func:`hinf_law`'s keywords."""
    n = len(plant.output_names)
    if len(plant.input_names) != n:
        raise ConfigError(f"{plant_label(plant)}: the controller needs as many inputs as states, got "
                          f"{len(plant.input_names)} and {n}")
    x_op = vector(x_op, n, "x_op")
    if steps_its_state(plant):
        t = float(getattr(plant, "t0", 0.0))
        Phi, Gamma, c = linearize_discrete_fd(plant, x_op, np.zeros(n), t, h)
        A, B, f_op = euler_equivalent(Phi, Gamma, c, x_op, np.zeros(n), h)
    else:
        A, B, f_op = linearize_nonlinear(plant.drift, n, x_op)
    return hinf_law(A, B, h, f_op=f_op, x_op=x_op, **design)
