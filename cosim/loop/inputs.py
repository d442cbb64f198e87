"""An observer that records the law's ``v`` and the clipped channels beside the applied input ``u``.

With an input map or actuator limits (:mod:`lbkan_fmu.actuation`) the
controller's output ``v`` and the input the plant receives ``u`` differ; the
Recorder keeps ``u`` (what the master hands the observers), this keeps ``v``
and, per channel, whether the limits cut it, at the same decimated samples
``k = 0, every, 2·every, …``.
"""

from __future__ import annotations

import numpy as np

from cosim.loop.recording import DecimatedSeries


class InputsObserver(DecimatedSeries):
    """Preallocated series of ``v`` (rows, n_u) and ``clipped`` (rows, n_u, bool).

    Parameters
    ----------
    controller : lbkan_fmu.actuation_kernels.ActuatedController
        Read after its step: ``v`` and ``clipped``.
    n_steps, every : int
        As for the Recorder.
    """

    def __init__(self, controller, n_steps: int, every: int):
        super().__init__(n_steps, every)
        self.controller = controller
        n_u = controller.actuation.n_u
        self.v = np.zeros((self.capacity, n_u))
        self.clipped = np.zeros((self.capacity, n_u), dtype=np.bool_)

    def observe(self, k, t, x, xd, u, sample) -> None:
        if k % self.every:
            return
        r = k // self.every
        self.v[r] = self.controller.v
        self.clipped[r] = self.controller.clipped

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"v": ..., "clipped": ...}`` of the samples reached."""
        r = self.reached()
        return {"v": self.v[:r], "clipped": self.clipped[:r]}
