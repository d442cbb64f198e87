"""What a run's record keeps: :class:`RecordingPlan` (the :class:`cosim.loop.observers.Recorder`'s
sizes and strides), :func:`record_sizes`, and :class:`DecimatedSeries`, the base of its companions."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RecordingPlan:
    """The sizes and strides of a run's record (:class:`cosim.loop.observers.Recorder`).

    Parameters
    ----------
    n_steps : int
    every : int
        Keep samples ``k = 0, every, 2·every, …``.
    n : int
        State dimension.
    h : float
    steady_from : float
        Start of the steady-state window, relative to ``t_0`` (s).
    snapshot_every : int, optional
        Keep ``θ̂`` (after the update) and the node input ranges at steps
        ``k = 0, snapshot_every, …`` and at the last step (default ``n_steps``).
    n_params, n_nodes : int
        Sizes of the controller's parameter vector and node ranges.
    chunk_steps : int
        Steps per chunk of a run that streams to a sink (rounded to a multiple of ``every``).
    n_u : int, optional
        Columns of ``u``: the number of plant inputs (default ``n``; an
        observe-only run's may differ).
    alpha : tuple of float, optional
        A second-order plant's ``α`` (n/2 values, ``x = [q; q̇]``): ``e`` is then the position error,
        ``r = ė + α e`` is recorded too and ``f`` is the lower half of the drift.  Empty: order 1.
    """

    n_steps: int
    every: int
    n: int
    h: float
    steady_from: float
    snapshot_every: int | None = None
    n_params: int = 0
    n_nodes: int = 0
    chunk_steps: int = 1 << 16
    n_u: int | None = None
    alpha: tuple[float, ...] = ()


def record_sizes(n_steps: int, every: int, snapshot_every: int) -> tuple[int, int]:
    """``(rows, snapshots)`` a whole run records: samples ``k = 0, every, …`` and θ̂ every
    ``snapshot_every`` steps plus the last step's."""
    return -(-n_steps // every), (n_steps - 1) // snapshot_every + 2


class DecimatedSeries:
    """Base of the companion observers that keep the samples ``k = 0, every, 2·every, …``.

    Holds ``every``, ``capacity`` (the rows to allocate for ``n_steps``) and, after
    ``finish``, ``steps``; :meth:`reached` is the number of rows filled.
    """

    def __init__(self, n_steps: int, every: int):
        self.every = int(every)
        self.capacity = (int(n_steps) + self.every - 1) // self.every
        self.steps = 0

    def finish(self, steps: int, status: str) -> None:
        self.steps = int(steps)

    def reached(self) -> int:
        """Rows of the samples reached: ``ceil(steps / every)``."""
        return (self.steps + self.every - 1) // self.every
