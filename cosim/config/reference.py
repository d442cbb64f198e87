"""``[reference]``: the desired trajectory ``xd(t)`` a run tracks.

Split out of :mod:`cosim.config.scenario`, which re-exports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.config.schema import need, need_span


@dataclass(frozen=True)
class ReferenceConfig:
    """``[reference]``: ``xd(t) = offset + a sin(b t + c)``.

    ``kind``: ``"sinusoid"`` (the one kind); ``offset`` added to every component.
    ``a ~ U(amplitude)``, ``b ~ U(frequency)`` (rad/s), ``c ~ U(phase)`` (rad),
    each a ``[low, high]`` pair.  ``per_component = false`` draws one
    ``(a, b, c)`` for all components (the paper), ``true`` one per component.
    """

    kind: str = "sinusoid"
    amplitude: tuple[float, float] = (0.5, 1.5)
    frequency: tuple[float, float] = (0.2, 0.5)
    phase: tuple[float, float] = (0.0, math.pi)
    per_component: bool = False
    offset: float = 0.0

    def __post_init__(self):
        need(self.kind == "sinusoid", "kind", f"expected \"sinusoid\", got {self.kind!r}")
        for key in ("amplitude", "frequency", "phase"):
            need_span(*getattr(self, key), key, strict=False)
