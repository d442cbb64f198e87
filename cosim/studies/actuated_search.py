"""``init-search`` on the built-in plant with an input map or actuator limits: the limits honoured.

The compiled block loops of :mod:`cosim.loop.search_lanes` apply the
controller's ``v`` to the plant as it is; with ``[plant] u_min``/``u_max``
or an input map a run applies ``u = map(v)`` clipped (and, with
``adapt_saturated = "freeze"``, leaves clipped channels out of the update):
:class:`lbkan_fmu.actuation_kernels.ActuatedController`, which only the
generic loop (:func:`cosim.loop.master.simulate`) runs on this plant.  So
each candidate is one run of that loop from the search scenario, keeping
only the Recorder's sums — the cost is the run's own ``J = h Σ ‖f(x_k) −
Φ̂_k‖² = rms_f² · horizon`` of the closed loop with the limits, ``inf`` when
it diverges — as :func:`cosim.studies.fmu_search.candidate_cost` does for an
FMU plant.  The generic loop is slower than the blocks (tens of µs a step
instead of about one per candidate): the candidates go to worker processes.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.config import scenario as sc
from cosim.errors import ConfigError, RunError
from cosim.loop.master import TRUNCATED, simulate
from cosim.loop.observers import F2, Recorder
from cosim.studies.search_objects import built_once

#: The search scenario's objects in this process, built once: ``(key, setup)``.
_BUILT: dict = {}


def actuated(scenario: sc.Scenario) -> bool:
    """The runs of ``scenario`` map or clip the controller's output (an ``ActuatedController``)."""
    return not scenario.plant.actuation().identity


def _objects(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int):
    """The plant, controller, reference and x(0) of the search scenario in this process (built once)."""
    return built_once(_BUILT, scenario, kind, horizon, search_seed)


def candidate_cost(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int, theta0) -> float:
    """``J`` of one candidate ``θ̂(0)`` (p,): the generic loop of the search scenario, limits applied."""
    s = _objects(scenario, kind, horizon, search_seed)
    r = scenario.replace(run__duration=horizon).run
    n_steps = r.n_steps
    rec = Recorder.for_cost(n_steps, scenario.plant.n, r.step, s.plant, s.controller)
    s.controller.reset(theta0)      # kept as θ̂(0): simulate's reset starts from it
    outcome = simulate(s.plant, s.controller, s.reference, r.t0, r.step, n_steps, [rec], s.x0,
                       state_limit=r.state_limit)
    return r.step * rec.acc[F2] if outcome.status == TRUNCATED else math.inf


def _task(shared, lo, hi, progress=None) -> np.ndarray:
    scenario, kind, horizon, search_seed, thetas = shared
    return np.array([candidate_cost(scenario, kind, horizon, search_seed, th) for th in thetas[lo:hi]])


def actuated_costs(scenario: sc.Scenario, kind: str, thetas: np.ndarray, horizon: float, search_seed: int,
                   workers: int = 1, progress=None) -> np.ndarray:
    """``J`` (C,) of every row of ``thetas`` (C, p); NaN where not scored (stopped by a signal).

    ``scenario`` without ``init`` files; ``workers`` processes (one: here);
    ``progress(done, total)`` as candidates finish.  The result does not
    depend on ``workers``.
    """
    from cosim.run.pool import costs_in_process, costs_in_workers

    C = thetas.shape[0]
    costs = np.full(C, np.nan)
    shared = (scenario, kind, horizon, search_seed, thetas)
    size = max(1, min(16, -(-C // max(1, workers))))
    tasks = [(lo, min(C, lo + size)) for lo in range(0, C, size)]
    if workers <= 1:
        costs_in_process(_task, shared, tasks, costs, progress, _BUILT.clear)
        return costs
    costs_in_workers(_task, shared, tasks, costs, workers, progress, _failed)
    return costs


def _failed(res, lo: int, hi: int) -> bool:
    """A task that did not end "ok" (a crash too) fails the search, naming its candidates."""
    raise (ConfigError if res.error_type == "config" else RunError)(
        f"init-search: candidates {lo}..{hi - 1}: {(res.message or res.status).strip().splitlines()[-1]}")
