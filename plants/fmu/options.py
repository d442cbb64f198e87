"""The options of an FMU plant, one record: what :class:`plants.fmu.plant.FMUPlant` takes beside the names.

``FMUPlant(path, inputs, states, drift, options)``: the variables the plant
moves are its arguments; how it runs them (the interface, start values, the
model-exchange solver, the log, the archive caps, the start time, observed
outputs, where ``x(0)`` goes, the event tolerance, the state map) is this
frozen record, checked by the plant at construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

from plants.fmu.archive import ArchiveLimits


@dataclass(frozen=True)
class FMUPlantOptions:
    """How an :class:`~plants.fmu.plant.FMUPlant` runs its FMU (every field has the plant's default).

    Attributes
    ----------
    kind : {"auto", "cs", "me"}
        Co-simulation, model exchange, or co-simulation when offered.
    start_values : mapping of str to float, int or bool
        Start values and parameters applied before every initialisation.
    integrator : {"rk4", "euler"}
        Model exchange only: the plant's fixed-step solver.
    n_substeps : int
        Model exchange only: solver steps per communication step.
    log_file : path-like, optional
        Where the FMU's own log messages go (``loggingOn`` is then true).
    limits : ArchiveLimits
        Caps for the extraction.
    t0 : float
        Start time for :meth:`~plants.fmu.plant.FMUPlant.reset` (``reset(t0=...)`` overrides it).
    observe : sequence of str
        Outputs recorded beside the states (any numeric, Boolean, String or Binary variable).
    x0_parameters : sequence of str
        Parameters that set the initial state (else ``x0`` goes to the states' start values).
    event_tolerance : float
        Model exchange: the width to which a state event is located (> 0).
    state_scale, state_offset : array_like, shape (n,), optional
        The measured state ``x = state_scale · y + state_offset`` of the state
        variables ``y`` (default ``x = y``; :mod:`plants.fmu.state_map`).
    """

    kind: str = "auto"
    start_values: Mapping[str, object] = field(default_factory=dict)
    integrator: str = "rk4"
    n_substeps: int = 1
    log_file: object = None
    limits: ArchiveLimits = ArchiveLimits()
    t0: float = 0.0
    observe: Sequence[str] = ()
    x0_parameters: Sequence[str] = ()
    event_tolerance: float = 1e-10
    state_scale: object = None
    state_offset: object = None
