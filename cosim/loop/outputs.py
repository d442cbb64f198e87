"""An observer that records a plant's further outputs (``[plant] observe``) beside the closed loop's.

It reads the plant through the optional plant method ``observed(t)`` and
its ``observe_groups`` (:mod:`plants.protocol`), at the same decimated
samples ``k = 0, every, 2·every, …`` as :class:`cosim.loop.observers.Recorder`,
into arrays allocated up front, one per dtype group: float64 for real
outputs, int64 (uint64 for UInt64) for integer and enumeration outputs —
never rounded through float — and bool for Boolean outputs.  The plant
writes String and Binary outputs to its log at each change.

A NaN or infinite real output ends the run (:class:`~lbkan_fmu.errors.RunError`
naming the output and the time: the runner makes it a failed run, the samples
before it kept) unless ``nonfinite = "allow"`` (``[plant] observe_nonfinite``):
a value the closed loop does not read can still be the point of the run.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.loop.recording import DecimatedSeries
from lbkan_fmu.errors import RunError


class OutputsObserver(DecimatedSeries):
    """Preallocated series of a plant's observed outputs.

    Parameters
    ----------
    plant : plants.Plant
        With ``observed(t)`` and ``observe_groups`` (e.g. :class:`plants.fmu.plant.FMUPlant`),
        already reset (the groups are known once the plant is running).
    n_steps, every : int
        As for the Recorder.
    nonfinite : {"fail", "allow"}
        A non-finite real output raises :class:`RunError` (``"fail"``) or is recorded.
    """

    def __init__(self, plant, n_steps: int, every: int, nonfinite: str = "fail"):
        super().__init__(n_steps, every)
        self.plant = plant
        rows = self.capacity
        self.groups = list(plant.observe_groups)
        self.labels = [label for _, labels in self.groups for label in labels]
        self.values = [np.zeros((rows, len(labels)), dtype=dtype) for dtype, labels in self.groups]
        self.t = np.zeros(rows)
        # The float groups, checked: integer and Boolean outputs cannot be non-finite.
        self.checked = [] if nonfinite == "allow" else [i for i, (dtype, _) in enumerate(self.groups)
                                                         if np.dtype(dtype).kind == "f"]

    def observe(self, k, t, x, xd, u, sample) -> None:
        if k % self.every:
            return
        r = k // self.every
        self.t[r] = t
        for dst, src in zip(self.values, self.plant.observed(t)):
            dst[r] = src
        for i in self.checked:
            row = self.values[i][r]
            if not math.isfinite(row.sum()):
                self._nonfinite(i, row, t)

    def _nonfinite(self, i: int, row: np.ndarray, t: float) -> None:
        j = int(np.flatnonzero(~np.isfinite(row))[0])
        raise RunError(f"non-finite observed output {self.groups[i][1][j]} = {row[j]} at t={t:g} "
                       f"([plant] observe_nonfinite = \"allow\" records it)")

    def arrays(self) -> dict[str, np.ndarray]:
        """``{label: (rows,) array}`` of what was reached, each output in its own dtype."""
        r = self.reached()
        out = {}
        for (_, labels), values in zip(self.groups, self.values):
            for j, label in enumerate(labels):
                out[label] = values[:r, j]
        return out
