"""The paper's four-state plant (docs/method.md §1): pure compiled right-hand side, thin stateful shell.

``ẋ = f(x) + u + d(t)`` with

    f1 = 4 tanh(x1 + sin(π x2))
    f2 = 5 exp(−(x2² + x3²)) − 2
    f3 = 3 sin(π (x1 + x4)) + 2 cos(π (x3 + x2))
    f4 = 4 / (1 + exp(−(x1 − x2))) + sin(2 x4) − 2
    d(t) = d_amp cos(d_freq t) on every component (paper: 0.1, 0.5), or any kind of
           :mod:`plants.disturbance` (evaluated at the stage times)

The input is held over each step.  ``integrator`` is ``"euler"`` (one forward
Euler step) or ``"rk4"`` (classical Runge–Kutta, ``d`` evaluated at the stage
times); ``n_substeps`` splits a communication step into equal substeps.  The
project's four-state FMUs implement the same formulas in the same order, so
the two plants agree to rounding.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import inline_kernel, interpreted, kernel, step_kernel

from lbkan_fmu.errors import ConfigError
from plants.builtin import EULER, INTEGRATORS, RK4, BuiltinPlant, integrator_code  # noqa: F401
from plants.disturbance import PAPER, DisturbanceParams, disturbance_into, paper
from plants.rk4 import euler_update, rk4_stepper



@inline_kernel
def drift(x, out):
    """The true drift ``f(x)`` of the paper plant, into ``out`` (shape (4,))."""
    pi = np.pi
    out[0] = 4.0 * np.tanh(x[0] + np.sin(pi * x[1]))
    out[1] = 5.0 * np.exp(-(x[1] * x[1] + x[2] * x[2])) - 2.0
    out[2] = 3.0 * np.sin(pi * (x[0] + x[3])) + 2.0 * np.cos(pi * (x[2] + x[1]))
    out[3] = 4.0 / (1.0 + np.exp(-(x[0] - x[1]))) + np.sin(2.0 * x[3]) - 2.0


class PlantParams(NamedTuple):
    """The plant's numbers a compiled loop needs (``integrator``: :data:`EULER` or :data:`RK4`).

    ``dist``: the disturbance; of kind ``paper`` (the default) ``d_amp``, ``d_freq`` are used, as
    before the other kinds, else :func:`plants.disturbance.disturbance_into` per channel.
    """

    d_amp: float
    d_freq: float
    integrator: int
    n_sub: int
    dist: DisturbanceParams = paper(4)


@inline_kernel
def scratch(C):
    """Scratch of :func:`advance_lanes` for ``C`` lanes: ``work`` (5, 4C), the stages' flat rows, and ``pt`` (4, 4).

    ``work`` is made flat here, not reshaped in the step: numba's ``reshape`` calls its
    C helper for the strides every time (in the fused loop, once a step)."""
    return np.zeros((5, 4 * C)), np.zeros((4, 4))


@inline_kernel
def _drift_flat(x, f, C, pt):
    """``f = f(x)`` per lane for ``x``, ``f`` flat views of (4, C) arrays (element ``i·C + c``).

    One lane is the plant's own state: :func:`drift` on it directly.  Several
    lanes are copied one by one into ``pt[0]`` (``pt[1]`` receives the drift),
    so that the one-lane kernel runs on contiguous arrays.
    """
    if C == 1:
        drift(x, f)
        return
    xs, fs = pt[0], pt[1]
    for c in range(C):
        for i in range(4):
            xs[i] = x[i * C + c]
        drift(xs, fs)
        for i in range(4):
            f[i * C + c] = fs[i]


@inline_kernel
def drift_lanes(x, f, pt):
    """``f[:, c] = f(x[:, c])`` for every lane ``c`` (x, f C-contiguous, shape (4, C)), through :func:`drift`."""
    _drift_flat(x.reshape(-1), f.reshape(-1), x.shape[1], pt)


@inline_kernel
def _slope(f, u, d, k):
    """``k = (f + u) + d`` with ``d = d(t)`` (the FMUs' order, for bitwise agreement); ``k`` may be ``f``."""
    for j in range(k.shape[0]):
        k[j] = f[j] + u[j] + d


@inline_kernel
def _slope_vec(f, u, d, C, k):
    """``k = (f + u) + d_i`` per channel, ``d`` (4,) for every lane (element ``i·C + c`` of the flat arrays)."""
    for j in range(k.shape[0]):
        k[j] = f[j] + u[j] + d[j // C]


def lanes_stepper(drift_flat):
    """The RK4 (or Euler) advance of every lane over the lane drift ``drift_flat(x, f, C, pt)``.

    Returns ``advance_flat(t, h, x, u, f, C, pp, work, pt)``: :func:`advance_lanes` on flat views
    (element ``i·C + c``), ``work`` (5, 4C) from :func:`scratch`.  The plant's own drift
    (:func:`_drift_flat`) makes the plant's; the Monte Carlo search's screening drift
    (:mod:`cosim.loop.screen_lanes`) the same integrator over vectorised math.  ``drift_flat`` is a
    free variable of the step, inlined where it is called, as :func:`plants.rk4.rk4_stepper` does.
    """

    @inline_kernel
    def stage_slope(ctx, j, t, xs, k):
        """RK4's slope ``k = (f(xs) + u) + d(t)`` per lane; ``ctx = (u, C, pp, pt)``.

        The slopes ``k2`` and ``k3`` (``j`` = 1, 2) share their time ``t + h/2``: ``d`` is computed
        for ``k2`` and kept in ``pt[2, 0]`` for ``k3`` (a ``cos`` less per step; the lanes use
        ``pt[0]``, ``pt[1]`` only, :func:`advance` ``pt[3]``)."""
        u, C, pp, pt = ctx
        drift_flat(xs, k, C, pt)
        if pp.dist.kind == PAPER:
            if j != 2:
                pt[2, 0] = pp.d_amp * np.cos(pp.d_freq * t)
            _slope(k, u, pt[2, 0], k)
        else:
            if j != 2:
                disturbance_into(pp.dist, t, pt[2])
            _slope_vec(k, u, pt[2], C, k)
        return 0

    rk4_step = rk4_stepper(stage_slope)

    @inline_kernel
    def advance_flat(t, h, x, u, f, C, pp, work, pt):
        hs = h / pp.n_sub
        k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
        for s in range(pp.n_sub):
            ts = t + s * hs
            if s > 0:
                drift_flat(x, f, C, pt)
            if pp.dist.kind == PAPER:
                _slope(f, u, pp.d_amp * np.cos(pp.d_freq * ts), k1)
            else:
                disturbance_into(pp.dist, ts, pt[2])
                _slope_vec(f, u, pt[2], C, k1)
            if pp.integrator == EULER:
                euler_update(x, hs, k1)
            else:
                rk4_step((u, C, pp, pt), ts, hs, x, xs, k1, k2, k3, k4)

    return advance_flat


_rk4_flat = lanes_stepper(_drift_flat)


@inline_kernel
def advance_lanes(t, h, x, u, f, pp, work, pt):
    """Advance every lane of ``x`` (4, C) in place from ``t`` to ``t + h`` with ``u`` (4, C) held.

    The one definition of the plant's integrator, for one state (``C = 1``,
    :func:`advance_known`) and for a block of candidates: every RK4 (or
    Euler) operation is elementwise, so it runs over the arrays as flat
    vectors, and only the drift looks at lanes.  ``x``, ``u``, ``f`` are
    C-contiguous; ``f`` holds ``f(x)`` on entry (the caller has it for its
    cost) and is scratch afterwards; ``work``, ``pt`` come from
    :func:`scratch`.  ``d(t)`` is computed once per stage time for all
    lanes; substep times are ``t + s·hs`` from the substep index, not
    accumulated.
    """
    C = x.shape[1]
    _rk4_flat(t, h, x.reshape(-1), u.reshape(-1), f.reshape(-1), C, pp, work, pt)


@step_kernel
def advance_known(t, h, x, u, f, pp, work, pt):
    """:func:`advance_lanes` for one state ``x`` (4,), ``u`` (4,), with ``f = f(x)`` (4,) known.

    A function of its own, without reference counts (:data:`lbkan_fmu.jit.step_kernel`): inlined into
    a loop that counts them, its views of ``work`` cost an atomic pair each."""
    _rk4_flat(t, h, x, u, f, 1, pp, work, pt)


@kernel
def advance(t, h, x, u, d_amp, d_freq, integrator, n_sub, work, pt):
    """Advance one state ``x`` (4,) in place from ``t`` to ``t + h`` with ``u`` (4,) held.

    :func:`advance_known` with ``f(x)`` computed here, into ``pt[3]``; ``work, pt = scratch(1)``.
    The plant's numbers come as scalars, not a :class:`PlantParams`: a Python caller
    (the generic loop, every step) pays numba's typing of each argument, and a
    named tuple's is several times a float's.
    """
    f = pt[3]
    drift(x, f)
    advance_known(t, h, x, u, f, PlantParams(d_amp, d_freq, integrator, n_sub, _paper_of(pt)), work, pt)


@inline_kernel
def _paper_of(pt):
    """A ``paper`` :class:`DisturbanceParams` for :func:`advance` (its arrays unread: ``d_amp``, ``d_freq`` are)."""
    v = pt[3]
    return DisturbanceParams(PAPER, v, 0.0, v, v, v, v, 1.0, np.uint64(0))


@kernel
def advance_with(t, h, x, u, pp, work, pt):
    """:func:`advance` with the whole :class:`PlantParams` (a disturbance other than the paper's)."""
    f = pt[3]
    drift(x, f)
    advance_known(t, h, x, u, f, pp, work, pt)


class FourStatePlant(BuiltinPlant):
    """The paper plant behind the :class:`plants.Plant` contract.

    Parameters
    ----------
    x0 : array_like, shape (4,)
        Default initial state for ``reset()``.
    integrator : {"euler", "rk4"}
    n_substeps : int
    d_amp, d_freq : float
        Disturbance ``d(t) = d_amp cos(d_freq t)``.
    disturbance : plants.disturbance.DisturbanceParams, optional
        Any other disturbance (4 channels); ``d_amp``, ``d_freq`` are then unused.
    """

    n = 4
    label = "four-state plant"
    input_names = ("u1", "u2", "u3", "u4")
    output_names = ("x1", "x2", "x3", "x4")

    def __init__(self, x0=(0.0, 0.0, 0.0, 0.0), integrator: str = "rk4", n_substeps: int = 1,
                 d_amp: float = 0.1, d_freq: float = 0.5, disturbance: DisturbanceParams | None = None):
        code, self.n_substeps = integrator_code(integrator, n_substeps)
        self.integrator = integrator
        self.d_amp = float(d_amp)
        self.d_freq = float(d_freq)
        self.disturbance = paper(4, self.d_amp, self.d_freq) if disturbance is None else disturbance
        self.params = PlantParams(self.d_amp, self.d_freq, code, self.n_substeps, self.disturbance)
        self._work, self._pt = interpreted(scratch)(1)      # interpreted: no machine code to load (jit.interpreted)
        self._start(x0)

    def advance(self, t: float, h: float, u) -> None:
        p = self.params
        if p.dist.kind == PAPER:        # scalars: numba types a named tuple of arrays slowly, every step
            advance(t, h, self._x, u, p.d_amp, p.d_freq, p.integrator, p.n_sub, self._work, self._pt)
        else:
            advance_with(t, h, self._x, u, p, self._work, self._pt)

    def drift(self, y) -> np.ndarray:
        out = np.empty(4)
        drift(np.asarray(y, dtype=float), out)
        return out
