"""Stateful shells over the compiled step kernel: one class for every Lyapunov-based network.

:class:`LyapunovController` holds ``θ̂``, the recurrent state and the scratch
arrays; the maths is :func:`lbkan_fmu.lyapunov.lb_step`.  ``LbKANController``
is the paper's controller (a KAN network); the Lb-DNN and Lb-LSTM baselines
are the same class with another network description.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lbkan_fmu import jit
from lbkan_fmu.errors import ConfigError
from lbkan_fmu.filtered_error import lb2_step, lb2_step_actuated
from lbkan_fmu.lyapunov import KernelState, arena_size, arena_views, lb_step, lb_step_actuated
from lbkan_fmu.networks.kinds import KIND_ORDER2
from lbkan_fmu.protocol import Sample


def _order2_step(kind, *args):
    """:func:`lbkan_fmu.filtered_error.lb2_step` of the controller's kind (``KIND_ORDER2 +`` the network's)."""
    return lb2_step(kind - KIND_ORDER2, *args)


def _order2_step_actuated(kind, *args):
    """:func:`lbkan_fmu.filtered_error.lb2_step_actuated` of the controller's kind."""
    return lb2_step_actuated(kind - KIND_ORDER2, *args)

_new_sample = tuple.__new__     # a Sample without namedtuple's Python-level __new__


@dataclass(frozen=True)
class LawGains:
    """Gains of the control and update laws (paper values by default).

    ``k_e`` feedback gain (``k_r`` of the second-order law), ``k_s`` sliding gain, ``gamma``
    adaptation gain (``Γ = γ I``), ``theta_bar`` radius of the projection ball; ``adapt = False``
    holds ``θ̂`` at ``θ̂(0)`` (the kernels get ``γ = 0``: the update adds exact zeros).
    """

    k_e: float = 11.0
    k_s: float = 0.01
    gamma: float = 4.2
    theta_bar: float = 5.0
    adapt: bool = True

    def __post_init__(self):
        for name in ("k_e", "gamma", "theta_bar"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"gain {name} must be > 0, got {getattr(self, name)}")
        if not self.k_s >= 0:
            raise ConfigError(f"gain k_s must be >= 0, got {self.k_s}")

    def array(self) -> np.ndarray:
        return np.array([self.k_e, self.k_s, self.gamma if self.adapt else 0.0, self.theta_bar])


@dataclass(frozen=True)
class SecondOrderLaw:
    """The second-order law's own numbers (:mod:`lbkan_fmu.filtered_error`): ``alpha`` (n values > 0,
    ``r = ė + α e``) and ``zeta_width`` = len(ζ)/n (2: ``ζ = [q; q̇]``, 5: ``[q; q̇; qd; q̇d; q̈d]``)."""

    alpha: tuple[float, ...]
    zeta_width: int = 2

    def __post_init__(self):
        if not (len(self.alpha) >= 1 and all(a > 0 for a in self.alpha)):
            raise ConfigError(f"alpha must be > 0, got {list(self.alpha)}")
        if self.zeta_width not in (2, 5):
            raise ConfigError(f"zeta_width must be 2 or 5 (len(ζ)/n), got {self.zeta_width}")


def checked_params(theta, p: int, name: str) -> np.ndarray:
    """A float copy of ``theta``; a ConfigError (a ValueError) naming ``name`` unless its shape is ``(p,)``."""
    theta = np.array(theta, dtype=float, copy=True)
    if theta.shape != (p,):
        raise ConfigError(f"{name}: parameters must have shape ({p},), got {theta.shape}")
    return theta


class LyapunovController:
    """Adaptive controller ``u = −Φ̂ − k_e e − k_s sgn(e) + ẋd``, ``θ̂̇ = proj(Γ Φ̂'ᵀ e)``.

    Parameters
    ----------
    network
        A network description with ``kind``, ``num_params``, ``state_size``,
        ``packed()`` and ``work()`` (e.g. :class:`lbkan_fmu.KAN`); input and
        output width must be equal (``n``).  A network with ``n_nodes``
        (the KAN) also gets the running input range of each node tracked.
    dt : float
        The control step, over which ``θ̂`` is integrated by forward Euler.
    theta0 : ndarray, shape (num_params,)
        Initial parameters ``θ̂(0)``.
    gains : LawGains
    name : str
    second_order : SecondOrderLaw, optional
        Run the second-order filtered-error law (:mod:`lbkan_fmu.filtered_error`, ``order = 2``):
        the network's first width is len(ζ), its last the number of inputs n.
    """

    def __init__(self, network, dt: float, theta0, gains: LawGains, name: str,
                 second_order: SecondOrderLaw | None = None):
        n_in, n = int(network.widths[0]), int(network.widths[-1])
        w = 1 if second_order is None else second_order.zeta_width
        if n_in != w * n:
            raise ConfigError(
                f"network input width {n_in} and output width {n} must be equal (n)" if second_order is None else
                f"network input width {n_in} must be len(ζ) = {w} x the output width {n} (second-order law)"
            )
        if not dt > 0:
            raise ConfigError(f"control step dt must be > 0, got {dt}")
        self.network = network
        self.name = name
        self.n = n
        self.order = 1 if second_order is None else 2
        self.dt = float(dt)
        self.gains = gains
        self.kind = int(network.kind) + (0 if second_order is None else KIND_ORDER2)
        self._ip, self._fp = network.packed()
        self._gains = gains.array()
        if second_order is not None:
            alpha = np.broadcast_to(np.asarray(second_order.alpha, dtype=float), (n,))
            self._gains = np.concatenate([self._gains, [float(w)], alpha])
        self._theta0 = self._checked(theta0)
        # θ̂, the gradient scratch and the work array in one block with a fixed
        # layout (lbkan_fmu.lyapunov.arena_views says why); interpreted, not loaded (jit.interpreted).
        # The second-order law keeps ζ at the end of the work array.
        p = network.num_params
        self._arena = np.zeros(jit.interpreted(arena_size)(p, network.work().size + (0 if w == 1 else n_in)))
        self._theta, self._g, self._work = jit.interpreted(arena_views)(self._arena, p)
        self._theta[:] = self._theta0
        self._state = np.zeros(network.state_size)
        self._ranges = np.empty((2, getattr(network, "n_nodes", 0)))
        self._e = np.empty(self.order * self.n)     # order 2: [e; r]
        self._u = np.empty(self.n)
        self._phi = np.empty(self.n)
        self._ready = self._stepped = False
        self.theta_norm = float(np.linalg.norm(self._theta))

    def _checked(self, theta) -> np.ndarray:
        return checked_params(theta, self.network.num_params, self.name)

    def reset(self, theta0=None) -> None:
        if theta0 is not None:
            self._theta0 = self._checked(theta0)
        self._theta[:] = self._theta0
        self._state[:] = 0.0
        self._ranges[0] = np.inf
        self._ranges[1] = -np.inf
        self.theta_norm = float(np.linalg.norm(self._theta))
        self._ready = True
        self._stepped = False

    def step(self, t, x, xd, xd_dot) -> np.ndarray:
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        step = lb_step if self.order == 1 else _order2_step
        self.theta_norm = step(self.kind, x, xd, xd_dot, self._theta, self._state, self._ip, self._fp,
                               self._work, self._g, self._e, self._gains, self.dt, self._u, self._phi,
                               self._ranges)
        self._stepped = True
        return self._u

    def step_actuated(self, t, x, xd, xd_dot, act, u, clipped, counts) -> np.ndarray:
        """:meth:`step` with the input map and limits ``act`` inside (:func:`lbkan_fmu.lyapunov.lb_step_actuated`).

        Fills ``u`` (the input to apply), ``clipped`` and ``counts``
        (:func:`lbkan_fmu.actuation.actuate`); returns the law's ``v``.
        """
        if not self._ready:
            raise RuntimeError(f"{self.name}: step() called before reset()")
        step = lb_step_actuated if self.order == 1 else _order2_step_actuated
        self.theta_norm = step(self.kind, x, xd, xd_dot, self._theta, self._state, self._ip, self._fp,
                               self._work, self._g, self._e, self._gains, self.dt, self._u, self._phi,
                               self._ranges, act, u, clipped, counts)
        self._stepped = True
        return self._u

    @property
    def filtered_error(self) -> np.ndarray:
        """``r = ė + α e`` (n,) of the last step (second-order law; order 1: ``e``), live."""
        return self._e[self.n:] if self.order == 2 else self._e

    @property
    def phi_hat(self):
        return self._phi if self._ready and self._stepped else None

    @property
    def u(self) -> np.ndarray:
        """The input of the last step (n,): the array :meth:`step` returns, written in place (by compiled loops too)."""
        return self._u

    @property
    def sample(self) -> Sample:
        """The declared sample (:class:`lbkan_fmu.protocol.Sample`): live ``θ̂`` and node ranges, no copy."""
        # Built every step of the generic loop: the tuple directly, phi_hat inlined (no Python calls).
        return _new_sample(Sample, (self._phi if self._stepped else None, self.theta_norm, self._theta,
                                    self._ranges))

    def get_params(self) -> np.ndarray:
        return self._theta.copy()

    @property
    def node_ranges(self) -> np.ndarray:
        """``(2, n_nodes)``: min and max of each network node's input since ``reset`` (KAN only)."""
        return self._ranges

    def set_params(self, theta) -> None:
        self._theta[:] = self._checked(theta)
        self.theta_norm = float(np.linalg.norm(self._theta))

    def kernel_arrays(self) -> KernelState:
        """The arrays a compiled loop drives directly (:class:`lbkan_fmu.lyapunov.KernelState`).

        Call :meth:`sync_after_kernel` when the loop is done.
        """
        if not self._ready:
            raise RuntimeError(f"{self.name}: kernel_arrays() called before reset()")
        return KernelState(self.kind, self._theta, self._state, self._ip, self._fp, self._work, self._g, self._gains,
                           self._phi, self._ranges)

    def sync_after_kernel(self) -> None:
        """Refresh derived state after a compiled loop advanced ``θ̂`` in place."""
        self.theta_norm = float(np.linalg.norm(self._theta))
        self._stepped = True


def into_ball(theta0, theta_bar: float) -> tuple[np.ndarray, float | None]:
    """``(θ̂(0) projected onto the ball ‖θ̂‖ ≤ θ̄, its norm before)``; the norm is None when inside.

    The projection law keeps θ̂ in the ball only from a start inside it; a start
    outside (an init file for another θ̄, a wide ``init_low/high``) would run unbounded.
    """
    theta0 = np.asarray(theta0, dtype=float)
    norm = float(np.linalg.norm(theta0))
    if not norm > theta_bar:
        return theta0, None
    out = theta0 * (theta_bar / norm)
    while np.linalg.norm(out) > theta_bar:        # rounding: never a hair outside
        out = np.nextafter(out, 0.0)
    return out, norm


def LbKANController(kan, dt: float, theta0, gains: LawGains = LawGains()) -> LyapunovController:
    """The Lb-KAN controller of the paper (``Γ = 4.2 I`` by default)."""
    return LyapunovController(kan, dt, theta0, gains, name="lbkan")


def LbDNNController(dnn, dt: float, theta0, gains: LawGains = LawGains(gamma=6.0)) -> LyapunovController:
    """The Lb-DNN baseline controller of the paper (``Γ = 6.0 I`` by default)."""
    return LyapunovController(dnn, dt, theta0, gains, name="lbdnn")


def LbLSTMController(lstm, dt: float, theta0, gains: LawGains = LawGains(gamma=20.0)) -> LyapunovController:
    """The Lb-LSTM baseline controller of the paper (``Γ = 20.0 I`` by default)."""
    return LyapunovController(lstm, dt, theta0, gains, name="lblstm")
