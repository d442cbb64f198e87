"""An observer that records a plant's further outputs (``[plant] observe``) beside the closed loop's.

It reads the plant through the optional plant method ``observed(t)`` and
its ``observe_groups`` (:mod:`plants.protocol`), at the same decimated
samples ``k = 0, every, 2·every, …`` as :class:`cosim.loop.observers.Recorder`,
into arrays allocated up front, one per dtype group: float64 for real
outputs, int64 (uint64 for UInt64) for integer and enumeration outputs —
never rounded through float — and bool for Boolean outputs.  The plant
writes String and Binary outputs to its log at each change.
"""

from __future__ import annotations

import numpy as np

from cosim.loop.observers import DecimatedSeries


class OutputsObserver(DecimatedSeries):
    """Preallocated series of a plant's observed outputs.

    Parameters
    ----------
    plant : plants.Plant
        With ``observed(t)`` and ``observe_groups`` (e.g. :class:`plants.fmu.plant.FMUPlant`),
        already reset (the groups are known once the plant is running).
    n_steps, every : int
        As for the Recorder.
    """

    def __init__(self, plant, n_steps: int, every: int):
        super().__init__(n_steps, every)
        self.plant = plant
        rows = self.capacity
        self.groups = list(plant.observe_groups)
        self.labels = [label for _, labels in self.groups for label in labels]
        self.values = [np.zeros((rows, len(labels)), dtype=dtype) for dtype, labels in self.groups]
        self.t = np.zeros(rows)

    def observe(self, k, t, x, xd, u, sample) -> None:
        if k % self.every:
            return
        r = k // self.every
        self.t[r] = t
        for dst, src in zip(self.values, self.plant.observed(t)):
            dst[r] = src

    def arrays(self) -> dict[str, np.ndarray]:
        """``{label: (rows,) array}`` of what was reached, each output in its own dtype."""
        r = self.reached()
        out = {}
        for (_, labels), values in zip(self.groups, self.values):
            for j, label in enumerate(labels):
                out[label] = values[:r, j]
        return out
