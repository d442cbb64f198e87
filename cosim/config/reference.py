"""``[reference]``: the desired trajectory ``xd(t)`` a run tracks.

Split out of :mod:`cosim.config.scenario`, which re-exports it.  The CSV of
``kind = "file"`` is read and checked by :mod:`cosim.config.reference_file`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.config.schema import FieldError, need, need_span

#: The reference kinds (:mod:`cosim.loop.signals` evaluates them).
KINDS = ("sinusoid", "step", "ramp", "square", "multisine", "file")

def _per_channel(values, n: int, key: str) -> tuple[tuple[float, ...], ...]:
    """``values`` (one list for all channels, or n lists) as n tuples; a FieldError naming ``key``."""
    if not values or not isinstance(values[0], tuple):
        return (tuple(values),) * n
    need(all(isinstance(v, tuple) for v in values), key, "expected one list of numbers or one list per channel")
    need(len(values) == n, key, f"expected one list for all channels or one per channel ({n}), got {len(values)}")
    return tuple(values)


def _one_or_n(values, n: int, key: str) -> tuple[float, ...]:
    need(len(values) in (1, n), key, f"expected 1 or {n} values (one per channel), got {len(values)}")
    return tuple(values) * n if len(values) == 1 else tuple(values)


@dataclass(frozen=True)
class ReferenceConfig:
    """``[reference]``: the desired trajectory ``xd(t)`` (n channels) and its derivative ``ẋd(t)``.

    ``kind``: ``"sinusoid"`` (the default, the paper's), ``"step"``, ``"ramp"``,
    ``"square"``, ``"multisine"`` or ``"file"``.  ``offset`` is added to every
    channel of every kind.

    ``"sinusoid"``: ``xd = offset + a sin(b t + c)`` with ``a ~ U(amplitude)``,
    ``b ~ U(frequency)`` (rad/s), ``c ~ U(phase)`` (rad), each a ``[low, high]``
    pair drawn from the run's seed; ``per_component = false`` draws one
    ``(a, b, c)`` for all components (the paper), ``true`` one per component.

    ``"step"``: ``times`` (s, strictly increasing) and ``levels``, each one list
    for all channels or one list per channel, as many levels as times:
    ``xd_i(t) = offset + levels_i[j]`` for ``times_i[j] ≤ t < times_i[j+1]``,
    ``offset`` before the first time, ``ẋd = 0`` (default: a unit step at 1 s).

    ``"ramp"``: ``slopes`` (1 or n values, per second) from ``start`` (s):
    ``xd = offset + slope (t − start)`` for ``t ≥ start``, ``offset`` before;
    ``ẋd = slope`` from ``start`` on, 0 before.

    ``"square"``: ``xd = offset + square_amplitude`` (1 or n values) over the
    first ``duty`` fraction (0 < duty < 1) of every ``period`` (s) counted from
    ``start``, ``offset − square_amplitude`` over the rest, ``offset`` before
    ``start``; ``ẋd = 0`` (the flats; the jumps are steps).

    ``"multisine"``: ``xd = offset + Σ_j amplitudes_j sin(frequencies_j t +
    phases_j)`` with ``amplitudes``, ``frequencies`` (rad/s) and ``phases`` (rad),
    as many of each, the same sum on every channel; ``ẋd`` its exact derivative.

    ``"file"``: ``file`` a CSV (relative to the scenario file) with the header
    ``t, xd1, …, xdn`` (or the state names: ``x1 …`` for the built-in plants,
    the ``[plant] states`` of an FMU) and optionally the derivative columns
    ``xd_dot1, …`` (or ``<name>_dot``), one row per sample, ``t`` strictly
    increasing.  ``xd`` is interpolated linearly between the samples and held
    at the first and last sample beyond the ends; ``ẋd`` is the slope of the
    current segment ``[t_j, t_{j+1})`` (its derivative columns, interpolated
    linearly, when given) and 0 beyond the ends.

    A second-order plant (``[plant] order = 2``) tracks ``qd`` and needs ``q̈d`` too: the sinusoid,
    ramp and multisine give their exact second derivative (the ramp's is 0: its ``q̇d`` jumps at
    ``start``), a ``file`` with derivative columns the slope of its interpolated ``q̇d``; ``step``,
    ``square`` and a file without derivative columns (``q̇d`` piecewise constant, ``q̈d`` impulses)
    are refused.
    """

    kind: str = "sinusoid"
    amplitude: tuple[float, float] = (0.5, 1.5)
    frequency: tuple[float, float] = (0.2, 0.5)
    phase: tuple[float, float] = (0.0, math.pi)
    per_component: bool = False
    offset: float = 0.0
    times: tuple[float, ...] | tuple[tuple[float, ...], ...] = (1.0,)
    levels: tuple[float, ...] | tuple[tuple[float, ...], ...] = (1.0,)
    slopes: tuple[float, ...] = (1.0,)
    start: float = 0.0
    square_amplitude: tuple[float, ...] = (1.0,)
    period: float = 10.0
    duty: float = 0.5
    amplitudes: tuple[float, ...] = (1.0,)
    frequencies: tuple[float, ...] = (0.5,)
    phases: tuple[float, ...] = (0.0,)
    file: str = ""

    def __post_init__(self):
        need(self.kind in KINDS, "kind", f"expected one of {', '.join(repr(k) for k in KINDS)}, got {self.kind!r}")
        for key in ("amplitude", "frequency", "phase"):
            need_span(*getattr(self, key), key, strict=False)
        if self.kind == "step":
            self.step_schedule(self._channels())
        need(self.period > 0, "period", f"expected a number > 0, got {self.period}")
        need(0.0 < self.duty < 1.0, "duty", f"expected a number in (0, 1), got {self.duty}")
        need(len(self.amplitudes) == len(self.frequencies) == len(self.phases) >= 1, "amplitudes",
             f"expected as many amplitudes, frequencies and phases (at least one), got {len(self.amplitudes)}, "
             f"{len(self.frequencies)} and {len(self.phases)}")
        need(self.kind != "file" or bool(self.file), "file", "expected the path of a CSV file for kind = \"file\"")

    def _channels(self) -> int:
        """The channels the step's lists give (1 when every list is for all): n is checked by :meth:`check`."""
        per = [len(v) for v in (self.times, self.levels) if v and isinstance(v[0], tuple)]
        return per[0] if per else 1

    def step_schedule(self, n: int) -> tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]:
        """Per channel ``(times, levels)`` of ``kind = "step"`` for n channels; ``()`` for other kinds.

        ``xd_i(t) = offset + levels_i[j]`` for ``times_i[j] ≤ t < times_i[j+1]``,
        ``offset`` before the first time; ``ẋd = 0``.  A FieldError naming the key
        for lists that do not fit n channels or times that do not increase.
        """
        if self.kind != "step":
            return ()
        times, levels = _per_channel(self.times, n, "times"), _per_channel(self.levels, n, "levels")
        for i, (ti, li) in enumerate(zip(times, levels)):
            need(len(ti) == len(li) >= 1, "levels",
                 f"expected as many levels as times (at least one) for channel {i + 1}, got {len(li)} and {len(ti)}")
            need(all(a < b for a, b in zip(ti, ti[1:])), "times",
                 f"expected strictly increasing times for channel {i + 1}, got {list(ti)}")
        return tuple(zip(times, levels))

    def per_channel(self, key: str, n: int) -> tuple[float, ...]:
        """The 1-or-n-values key ``key`` (``slopes``, ``square_amplitude``) as n values."""
        return _one_or_n(getattr(self, key), n, key)

    def check_smooth(self, n: int, names: tuple[str, ...] = ()) -> None:
        """The reference gives ``q̈d`` (``[plant] order = 2``, class docstring); a FieldError naming the key."""
        need(self.kind not in ("step", "square"), "kind",
             f"{self.kind!r} has no second derivative (q̈d) for a second-order plant (order = 2); "
             f"use \"sinusoid\", \"ramp\", \"multisine\" or a \"file\" with derivative columns")
        if self.kind == "file":
            from cosim.config.reference_file import read_reference

            try:
                _, _, xd_dot = read_reference(self.file, n, names)
            except ValueError as exc:
                raise FieldError("file", str(exc)) from None
            need(xd_dot is not None, "file",
                 f"{self.file}: a linearly interpolated reference has no q̈d for a second-order plant (order = 2); "
                 f"add the derivative columns (xd_dot1, ...)")

    def check(self, n: int, names: tuple[str, ...] = ()) -> None:
        """What needs the plant's n channels (and state ``names``, for a CSV's header); FieldError naming the key."""
        if self.kind == "step":
            self.step_schedule(n)
        elif self.kind == "ramp":
            self.per_channel("slopes", n)
        elif self.kind == "square":
            self.per_channel("square_amplitude", n)
        elif self.kind == "file":
            from cosim.config.reference_file import read_reference

            try:
                read_reference(self.file, n, names)
            except ValueError as exc:
                raise FieldError("file", str(exc)) from None
