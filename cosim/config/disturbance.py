"""``[disturbance]``: the disturbance ``d(t)`` on the plant (:mod:`plants.disturbance` evaluates it)."""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

from cosim.config.schema import need

#: The kinds; ``""`` (the default) is ``"paper"`` on the built-in plants and ``"none"`` on an FMU.
KINDS = ("", "paper", "none", "constant", "step", "sinusoid", "noise")

_log = logging.getLogger(__name__)
_said: set = set()


@dataclass(frozen=True)
class DisturbanceConfig:
    """``[disturbance]``: ``d(t)`` added to the plant's derivative (built-in plants, at every RK4 stage
    time) or to an FMU's inputs after the limits.

    ``kind``: ``"paper"`` (``amplitude cos(frequency t)`` on every channel with
    the first values of ``amplitude`` and ``frequency``: the paper's
    ``0.1 cos(0.5 t)`` by default), ``"none"``, ``"constant"`` (``level``),
    ``"step"`` (``level`` from ``time`` (s) on, 0 before), ``"sinusoid"``
    (``amplitude sin(frequency t + phase)``, rad/s and rad, per channel) or
    ``"noise"`` (band-limited Gaussian noise of standard deviation ``std`` and
    band ``bandwidth`` (Hz): knots every ``1 / (2 bandwidth)`` s, linearly
    interpolated, from a counter-based generator keyed by the run's seed,
    docs/guide/signals.md).  Empty (the default): ``"paper"`` on the built-in
    plants, ``"none"`` on an FMU.  ``level``, ``amplitude``, ``frequency``,
    ``phase``, ``std``: 1 value for every channel or one per channel.

    On an FMU the disturbance enters after the input map and the limits:
    ``u_fmu = clip(B⁻¹ v + offset) + B⁻¹ d`` (``B`` the ``[plant]
    input_matrix``, or ``input_scale`` as its diagonal), with ``d = d(t_k)`` held
    over the step; the recorded ``u`` is without it, the series ``d`` holds
    ``d(t_k)``.  On a second-order FMU (``[plant] order = 2``, ``q̈ = f + B τ + d``) ``d`` acts on
    ``q̈`` with ``τ``: one channel per input (n, not the 2n states).  The old
    ``[plant] d_amp``, ``d_freq`` are aliases of ``kind = "paper"`` (with a warning); given with a
    ``[disturbance]`` they are an error.
    """

    kind: str = ""
    level: tuple[float, ...] = (0.5,)
    time: float = 1.0
    amplitude: tuple[float, ...] = (0.1,)
    frequency: tuple[float, ...] = (0.5,)
    phase: tuple[float, ...] = (0.0,)
    std: tuple[float, ...] = (0.1,)
    bandwidth: float = 5.0

    def __post_init__(self):
        need(self.kind in KINDS, "kind", f"expected one of {', '.join(repr(k) for k in KINDS[1:])}, got "
                                         f"{self.kind!r}")
        for key in ("level", "amplitude", "frequency", "phase", "std"):
            need(len(getattr(self, key)) >= 1, key, "expected 1 value or one per channel, got none")
        need(all(s >= 0 for s in self.std), "std", f"expected values >= 0, got {list(self.std)}")
        need(self.bandwidth > 0 and math.isfinite(1 / (2 * self.bandwidth)), "bandwidth",
             f"expected a number > 0 (Hz), got {self.bandwidth}")

    def check(self, n: int, per: str = "channel") -> None:
        """The per-channel keys fit n channels (``per`` says what a channel is); a FieldError naming the key."""
        for key in ("level", "amplitude", "frequency", "phase", "std"):
            v = getattr(self, key)
            need(len(v) in (1, n), key, f"expected 1 or {n} values (one per {per}), got {len(v)}")


def channels(plant) -> tuple[int, str]:
    """``(channels of d, what one is)`` for a ``[plant]``: its n states, or on a second-order FMU its n_q
    inputs (d enters with τ, ``u_fmu = … + B⁻¹ d``; the states are ``[q; q̇]``, 2 n_q)."""
    if plant.order == 2 and plant.kind in ("fmu", "ssp"):
        return plant.n_q, "input: d acts on q̈ with τ for order = 2"
    return plant.n, "channel"


def check_aliases(dist: DisturbanceConfig, plant) -> bool:
    """The old ``[plant] d_amp``, ``d_freq`` are in use (on a built-in plant); a FieldError naming the key
    when a ``[disturbance]`` table is given too.  Reads ``plant.d_amp``, ``d_freq``, ``kind`` and ``dist``."""
    aliased = (plant.d_amp, plant.d_freq) != (0.1, 0.5)
    if aliased and plant.kind not in ("fmu", "ssp"):
        key = "plant.d_amp" if plant.d_amp != 0.1 else "plant.d_freq"
        need(dist == DisturbanceConfig(), key, "the old disturbance keys d_amp, d_freq and a [disturbance] table "
                                               "are given together: keep [disturbance] (kind = \"paper\", "
                                               "amplitude, frequency)")
        return True
    return False


def resolve(dist: DisturbanceConfig, plant, source: str = "", warn: bool = False) -> DisturbanceConfig:
    """The disturbance a run applies: ``kind`` filled in for the plant, the old ``[plant] d_amp``,
    ``d_freq`` taken as ``"paper"`` (a FieldError when a ``[disturbance]`` is given too; with ``warn``
    a warning, once per ``source``, that they are old names)."""
    if check_aliases(dist, plant):
        if warn and source not in _said:
            _said.add(source)
            _log.warning("%s: [plant] d_amp, d_freq are old names: write [disturbance] kind = \"paper\", "
                         "amplitude = [%g], frequency = [%g]", source or "scenario", plant.d_amp, plant.d_freq)
        return dataclasses.replace(dist, kind="paper", amplitude=(plant.d_amp,), frequency=(plant.d_freq,))
    if dist.kind:
        return dist
    return dataclasses.replace(dist, kind="none" if plant.kind in ("fmu", "ssp") else "paper")
