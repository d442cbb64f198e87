"""The one form every linear rival takes in our loop: a discrete state-space law on the error.

Every linear design (``lqr``, ``lqi``, ``pid``, ``place``, ``gain_scheduled``, ``hinf``) ends as a
:class:`LinearLaw`: what a design module computes once, what the generic loop's controller steps in
numpy and what the compiled kernel (:mod:`lbkan_fmu.linear.kernels`) steps without Python.  The
designs differ only in the numbers; the step is the same for all of them.

The step at ``t_k`` (``v`` lives where every controller of the project is designed: ``ẋ = f(x) + v
+ d``; the plant's input map and limits turn it into ``u``, :mod:`lbkan_fmu.actuation`):

1. ``e = x − xd``; ``s = xd[schedule_index]`` (gain scheduling, below).
2. ``ff = ẋd`` (``feedforward = "xd_dot"``) or ``ff = G (ẋd − f_lin(xd))`` with ``f_lin(x) = b0(s) +
   A_f(s) x`` (``"model"``; ``G`` the pseudo-inverse of the model's input matrix, the identity when
   there is none); ``Φ̂ = f_lin(x)`` under ``"model"``, else 0.
3. ``v = ff − (D(s) e + C z)``.
4. ``u = actuate(v)`` (map, clip).  ``v_sat``: ``v`` where no channel was clipped, else the clipped
   ``u`` mapped back into ``v``.
5. ``z ← A z + B e + K_aw (v_sat − v)`` (back-calculation anti-windup; ``K_aw`` zero without it).
   Under ``anti_windup = "freeze"`` a row ``i`` with ``integrator_channel[i] = c ≥ 0`` keeps its value
   while channel ``c`` is clipped (every such row while any channel of a full input matrix is).

Gain scheduling: ``D``, ``A_f`` and ``b0`` are given at ``N`` sorted points ``s_grid`` and
interpolated piecewise linearly in ``s``, held constant beyond the ends; ``N = 1`` is a fixed law.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lbkan_fmu.errors import ConfigError, require

FEEDFORWARDS = ("xd_dot", "model")
ANTI_WINDUPS = ("freeze", "back-calculation", "none")


@dataclass(frozen=True)
class LinearLaw:
    """A linear rival as the loop steps it (module docstring), ``n`` states, ``nz`` controller states.

    Parameters
    ----------
    D : ndarray, shape (N, n, n)
        Direct gain on ``e`` at each schedule point.
    A : ndarray, shape (nz, nz)
    B : ndarray, shape (nz, n)
    C : ndarray, shape (n, nz)
        The controller state's update and output matrices (discrete, at the control step ``h``).
    K_aw : ndarray, shape (nz, n)
        Back-calculation gain (zeros without back-calculation).
    integrator_channel : ndarray of int, shape (nz,)
        The input channel whose clipping freezes row ``i`` under ``"freeze"``; −1: never frozen.
    anti_windup : {"freeze", "back-calculation", "none"}
    feedforward : {"xd_dot", "model"}
    A_f : ndarray, shape (N, n, n)
    b0 : ndarray, shape (N, n)
        The affine drift model ``f_lin(x) = b0 + A_f x`` at each schedule point (``"model"``; zeros
        otherwise).
    G : ndarray, shape (n, n)
        The feedforward's input-matrix pseudo-inverse (the identity for ``ẋ = f + v``).
    s_grid : ndarray, shape (N,)
        Sorted schedule points (one point: any value).
    schedule_index : int
        The component of ``xd`` the gains are scheduled on.
    h : float
        The control step the discrete matrices are for (checked against the run's).
    name : str
        The controller kind (``"lqi"``).
    z0 : ndarray, shape (nz,)
        The controller state at ``reset`` (zeros by default).
    """

    D: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K_aw: np.ndarray
    integrator_channel: np.ndarray
    anti_windup: str
    feedforward: str
    A_f: np.ndarray
    b0: np.ndarray
    G: np.ndarray
    s_grid: np.ndarray
    schedule_index: int
    h: float
    name: str
    z0: np.ndarray = field(default=None)

    def __post_init__(self):
        D = np.asarray(self.D, dtype=float)
        if D.ndim != 3 or D.shape[1] != D.shape[2] or D.shape[0] < 1:
            raise ConfigError(f"{self.name}: D must have shape (N, n, n), got {D.shape}")
        N, n = D.shape[0], D.shape[1]
        nz = np.shape(self.A)[0] if np.ndim(self.A) == 2 else 0
        shapes = {"A": (nz, nz), "B": (nz, n), "C": (n, nz), "K_aw": (nz, n), "A_f": (N, n, n), "b0": (N, n),
                  "G": (n, n), "s_grid": (N,)}
        for key, shape in shapes.items():
            value = np.asarray(getattr(self, key), dtype=float).reshape(shape) if np.size(getattr(self, key)) == \
                int(np.prod(shape)) else None
            if value is None:
                raise ConfigError(f"{self.name}: {key} must have shape {shape}, got {np.shape(getattr(self, key))}")
            if not np.all(np.isfinite(value)):
                raise ConfigError(f"{self.name}: {key} has non-finite entries")
            object.__setattr__(self, key, value)
        object.__setattr__(self, "D", D)
        ic = np.asarray(self.integrator_channel, dtype=np.int64).reshape(nz)
        if np.any((ic < -1) | (ic >= n)):
            raise ConfigError(f"{self.name}: integrator_channel entries must be -1 or a channel in [0, {n})")
        object.__setattr__(self, "integrator_channel", ic)
        z0 = np.zeros(nz) if self.z0 is None else np.asarray(self.z0, dtype=float).reshape(nz)
        object.__setattr__(self, "z0", z0)
        checks = (
            (not np.any(np.diff(self.s_grid) <= 0), "the schedule points must increase strictly"),
            (0 <= self.schedule_index < n, f"schedule_index must be in [0, {n}), got {self.schedule_index}"),
            (self.anti_windup in ANTI_WINDUPS,
             f"anti_windup must be one of {list(ANTI_WINDUPS)}, got {self.anti_windup!r}"),
            (self.feedforward in FEEDFORWARDS,
             f"feedforward must be one of {list(FEEDFORWARDS)}, got {self.feedforward!r}"),
            (self.h > 0, f"the control step h must be > 0, got {self.h}"),
        )
        require(checks, self.name)

    @property
    def n(self) -> int:
        """The state (and input) dimension."""
        return self.D.shape[1]

    @property
    def nz(self) -> int:
        """The number of controller states."""
        return self.A.shape[0]

    @classmethod
    def static(cls, K, name: str, h: float, feedforward: str = "xd_dot", A_f=None, b0=None, G=None) -> "LinearLaw":
        """A law without controller state, ``v = ff − K e`` (LQR, pole placement), ``K`` shape (n, n)."""
        K = np.asarray(K, dtype=float)
        n = K.shape[0]
        return cls(D=K[None], A=np.zeros((0, 0)), B=np.zeros((0, n)), C=np.zeros((n, 0)), K_aw=np.zeros((0, n)),
                   integrator_channel=np.zeros(0, np.int64), anti_windup="none", feedforward=feedforward,
                   A_f=(np.zeros((n, n)) if A_f is None else A_f)[None], b0=(np.zeros(n) if b0 is None else b0)[None],
                   G=np.eye(n) if G is None else G, s_grid=np.zeros(1), schedule_index=0, h=h, name=name)


def pack(law: LinearLaw) -> tuple[np.ndarray, np.ndarray]:
    """``(ip, fp)``: the law in the layout of :mod:`lbkan_fmu.linear.kernels` (its module docstring).

    Kept free of numba (the kernels' module compiles): the codes are the positions in
    :data:`ANTI_WINDUPS` (``"none"`` 0, ``"freeze"`` 1, ``"back-calculation"`` 2).
    """
    n, nz, N = law.n, law.nz, law.D.shape[0]
    aw = {"none": 0, "freeze": 1, "back-calculation": 2}[law.anti_windup]
    use_g = int(not np.array_equal(law.G, np.eye(n)))
    ip = np.concatenate([[n, nz, N, law.schedule_index, int(law.feedforward == "model"), aw, use_g],
                         law.integrator_channel]).astype(np.int64)
    fp = np.concatenate([a.ravel() for a in (law.D, law.A, law.B, law.C, law.K_aw, law.A_f, law.b0, law.G,
                                             law.s_grid)]).astype(float)
    return ip, fp
