"""``[controller.hinf]`` and ``[controller.mrac]``: the robust and the classical adaptive rival (issue 26).

One frozen dataclass per table, a field of :class:`cosim.config.controllers.ControllerConfig` of the
kind's name; what needs the plant's dimension ``n`` is checked when the controller is built
(:mod:`cosim.run.build`), the rest here.  The laws: docs/guide/adaptive-rivals.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.config.schema import need


@dataclass(frozen=True)
class HinfConfig:
    """``[controller.hinf]``: mixed-sensitivity H∞ (``control.mixsyn``, needs slycot: ``pip install
    'lbkan-fmu[robust]'``) on the plant's linearisation (:mod:`lbkan_fmu.linear.hinf`).

    Weights ``W1 = (s/M + ω_b)/(s + 10⁻³ ω_b)`` on ``S`` and ``W2 = effort`` on ``K S``, per channel:
    ``bandwidth`` ω_b (rad/s), ``margin`` M (> 1, the peak of |S| allowed), ``effort``.  ``shift``: the
    design is made on ``A − shift·I`` (poles on the imaginary axis) and refused unless it stabilises
    the unshifted linearisation.  ``feedforward``, ``x_op``: as for ``[controller.lqr]``.
    """

    bandwidth: float = 10.0
    margin: float = 2.0
    effort: float = 0.1
    shift: float = 0.01
    feedforward: str = "xd_dot"
    x_op: tuple[float, ...] = ()

    def __post_init__(self):
        need(self.bandwidth > 0, "bandwidth", f"expected a number > 0 (rad/s), got {self.bandwidth}")
        need(self.margin > 1, "margin", f"expected a number > 1 (the peak of |S|), got {self.margin}")
        need(self.effort > 0, "effort", f"expected a number > 0, got {self.effort}")
        need(self.shift >= 0, "shift", f"expected a number >= 0, got {self.shift}")
        need(self.feedforward in ("xd_dot", "model"), "feedforward",
             f"expected \"xd_dot\" or \"model\", got {self.feedforward!r}")


@dataclass(frozen=True)
class MRACConfig:
    """``[controller.mrac]``: direct model-reference adaptive control (:mod:`lbkan_fmu.mrac`).

    The reference model ``ẋm = Am xm + Bm r``: ``am`` (n×n, Hurwitz; empty: ``−rate·I``) and ``bm``
    (n×n, invertible; empty: ``rate·I``); ``rate`` (1/s) the reference model's default bandwidth.
    ``q``: ``Q`` of ``Amᵀ P + P Am = −Q``, one value (times the identity) or ``n`` (a diagonal).
    ``b``: the input matrix in the controller's ``v``-space (empty: the identity, as the input map
    ``[plant] input_matrix`` makes it).  ``gammas``: ``[γx, γr, γθ]``, the adaptation gains
    ``Γx = γx I``, ``Γr = γr I``, ``Γθ = γθ I``.  ``theta_bar``: radius of the one projection ball over
    the stacked ``(Kx, Kr, θ)``.  ``regressor``: ``φ(x)``, ``"state_bias"`` (``[x; 1]``), ``"bias"``
    (``[1]``) or ``"none"``.
    """

    am: tuple[tuple[float, ...], ...] = ()
    bm: tuple[tuple[float, ...], ...] = ()
    rate: float = 10.0
    q: tuple[float, ...] = (1.0,)
    b: tuple[tuple[float, ...], ...] = ()
    gammas: tuple[float, float, float] = (1000.0, 1000.0, 1000.0)
    theta_bar: float = 100.0
    regressor: str = "state_bias"

    def __post_init__(self):
        from lbkan_fmu.mrac_design import REGRESSORS, hurwitz_message       # (numpy: not at the CLI's import)

        if self.am:
            bad = hurwitz_message(self.am) if len({len(row) for row in self.am}) == 1 else "expected equal rows"
            need(not bad, "am", bad)
        need(self.rate > 0, "rate", f"expected a number > 0, got {self.rate}")
        need(len(self.q) >= 1 and min(self.q) > 0, "q", f"expected values > 0, got {list(self.q)}")
        need(min(self.gammas) > 0, "gammas", f"expected 3 numbers > 0 ([γx, γr, γθ]), got {list(self.gammas)}")
        need(self.theta_bar > 0, "theta_bar", f"expected a number > 0, got {self.theta_bar}")
        need(self.regressor in REGRESSORS, "regressor",
             f"expected one of {', '.join(repr(r) for r in REGRESSORS)}, got {self.regressor!r}")
