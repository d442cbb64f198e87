"""``[controller.lqi]``, ``[controller.pid]``, ``[controller.place]``, ``[controller.gain_scheduled]``: the linear rivals.

Each is designed once from the plant's linearisation (:mod:`lbkan_fmu.linear.rival_designs`; the rules
in docs/guide/rivals.md).  Values that depend on the plant's size (one value or one per state) are
checked when the controller is built.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.config.schema import need

_FEEDFORWARDS = ("xd_dot", "model")
_ANTI_WINDUPS = ("freeze", "back-calculation", "none")


def _common(cfg) -> None:
    need(cfg.feedforward in _FEEDFORWARDS, "feedforward",
         f"expected \"xd_dot\" or \"model\", got {cfg.feedforward!r}")
    if hasattr(cfg, "anti_windup"):
        need(cfg.anti_windup in _ANTI_WINDUPS, "anti_windup",
             f"expected \"freeze\", \"back-calculation\" or \"none\", got {cfg.anti_windup!r}")
        need(cfg.k_aw >= 0, "k_aw", f"expected a number >= 0, got {cfg.k_aw}")


@dataclass(frozen=True)
class LQIConfig:
    """``[controller.lqi]``: LQR with integral action on ``e`` (``control.lqr`` on the system with ``ż = e``).

    ``q``, ``r``: the state and input weights (one value times the identity, or ``n`` values);
    ``q_i``: the weight on the integral states.  ``feedforward``: ``"xd_dot"`` or ``"model"`` (as
    the LQR's); ``x_op``: the operating point (empty: the origin).  ``anti_windup``: ``"freeze"``
    (an integrator holds while its input is clipped), ``"back-calculation"`` (the integral part is
    pulled toward the saturated input at rate ``k_aw``, 1/s) or ``"none"``.
    """

    q: tuple[float, ...] = (1.0,)
    r: tuple[float, ...] = (0.01,)
    q_i: tuple[float, ...] = (1.0,)
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()
    anti_windup: str = "freeze"
    k_aw: float = 1.0

    def __post_init__(self):
        need(len(self.q) >= 1 and min(self.q) >= 0, "q", f"expected values >= 0, got {list(self.q)}")
        need(len(self.r) >= 1 and min(self.r) > 0, "r", f"expected values > 0, got {list(self.r)}")
        need(len(self.q_i) >= 1 and min(self.q_i) >= 0, "q_i", f"expected values >= 0, got {list(self.q_i)}")
        _common(self)


@dataclass(frozen=True)
class PIDConfig:
    """``[controller.pid]``: a PID per channel with a filtered derivative ``kd N s / (s + N)``.

    ``kp``, ``ki``, ``kd``: the gains (one value or one per state); with ``kp`` or ``ki`` given
    they are used as they are (an empty one is zero), else ``kp`` and ``ki`` come from per-channel
    pole placement on the linearisation: each channel's ``ė_i = a_ii e_i + b_ii v_i`` closed with
    the PID gets the poles of ``s² + 2 zeta bandwidth s + bandwidth²`` (``bandwidth`` rad/s,
    ``zeta`` the damping; ``kd`` default 0).  ``n_filter``: the derivative filter's ``N`` (rad/s).
    ``feedforward``, ``x_op``, ``anti_windup``, ``k_aw``: as for ``[controller.lqi]``.
    """

    kp: tuple[float, ...] = ()
    ki: tuple[float, ...] = ()
    kd: tuple[float, ...] = ()
    bandwidth: float = 2.0
    zeta: float = 1.0
    n_filter: float = 100.0
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()
    anti_windup: str = "freeze"
    k_aw: float = 1.0

    def __post_init__(self):
        need(self.bandwidth > 0, "bandwidth", f"expected a number > 0, got {self.bandwidth}")
        need(self.zeta > 0, "zeta", f"expected a number > 0, got {self.zeta}")
        need(self.n_filter > 0, "n_filter", f"expected a number > 0, got {self.n_filter}")
        _common(self)


@dataclass(frozen=True)
class PlaceConfig:
    """``[controller.place]``: state feedback by pole placement (``control.place``).

    ``poles``: the closed-loop poles of the linearisation (``n`` real values < 0); empty: from
    ``bandwidth`` (rad/s), ``−bandwidth (1 + 0.1 i)`` for ``i = 0 … n − 1``.  ``feedforward``,
    ``x_op``: as for ``[controller.lqr]``.
    """

    poles: tuple[float, ...] = ()
    bandwidth: float = 5.0
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()

    def __post_init__(self):
        need(self.bandwidth > 0, "bandwidth", f"expected a number > 0, got {self.bandwidth}")
        _common(self)


@dataclass(frozen=True)
class GainScheduledConfig:
    """``[controller.gain_scheduled]``: LQR gains at operating points, interpolated on one component of ``xd``.

    ``index``: the component of ``xd`` scheduled on (0-based).  ``grid``: the points (increasing);
    empty: ``points`` values evenly spaced over the range ``xd[index]`` takes along the reference
    over the run.  At each point the plant is linearised at ``x_op`` (empty: the origin) with
    component ``index`` set to the point, and ``control.lqr`` with ``q``, ``r`` gives its gain.
    ``feedforward``: as for ``[controller.lqr]``.
    """

    q: tuple[float, ...] = (1.0,)
    r: tuple[float, ...] = (0.01,)
    index: int = 0
    grid: tuple[float, ...] = ()
    points: int = 5
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()

    def __post_init__(self):
        need(len(self.q) >= 1 and min(self.q) >= 0, "q", f"expected values >= 0, got {list(self.q)}")
        need(len(self.r) >= 1 and min(self.r) > 0, "r", f"expected values > 0, got {list(self.r)}")
        need(self.index >= 0, "index", f"expected an integer >= 0, got {self.index}")
        need(1 <= self.points <= 1000, "points", f"expected an integer in [1, 1000], got {self.points}")
        need(all(b > a for a, b in zip(self.grid, self.grid[1:])), "grid",
             f"expected increasing values, got {list(self.grid)}")
        _common(self)
