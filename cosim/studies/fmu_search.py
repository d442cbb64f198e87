"""``init-search`` on an FMU plant that outputs its drift: candidates over worker processes, one FMU each.

The cost is the built-in search's (:mod:`cosim.studies.init_search`):
``J = h Σ_{k=0}^{N−1} ‖f(x_k) − Φ̂_k‖²``, ``f`` read from the FMU's ``drift``
outputs, ``inf`` when the loop diverges (or the FMU ends or fails the run).
Each candidate is one run of the compiled FMU loop
(:func:`cosim.loop.fmu_fast.try_fmu_compiled`) from the search scenario —
the run with the search seed, so ``x(0)`` and the reference are drawn as for
the built-in plant — with the Recorder keeping only its sums (one row, two
snapshots); the FMU is reset (``fmi2Reset``/``fmi3Reset`` and a new
initialisation) before every candidate, so a candidate's ``J`` depends on
nothing but its ``θ̂(0)``.

Blocks.  Where the candidates can go together (:func:`cosim.studies.fmu_blocks.batch_unfit`:
co-simulation, Lb-KAN without an input map or limits), a task is a block of
candidates, each on its own instance of the FMU (``C`` instances per worker,
built once and reset before every block), advanced together through
:func:`cosim.loop.fmu_search_lanes.kan_fmu_block_costs`: the built-in
search's batched controller step with each lane's FMU called in compiled
code — each lane's ``J`` the very number of :func:`candidate_cost`.  Else a
task is one candidate through :func:`candidate_cost`.

An FMU instance is not thread-safe, so the tasks go to worker
processes (:func:`cosim.run.pool.run_chunked`), each building its own plants
once and scoring the tasks it is handed; candidate ``i`` is row ``i`` of
the draw whatever the worker count or block size.  A worker that crashes (the FMU killed
its process) costs only the candidate it was on (``J = inf``): a crashed
block's candidates are scored again one at a time.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.config import scenario as sc
from cosim.errors import ConfigError, RunError
from cosim.loop import stop
from cosim.loop.master import TRUNCATED
from cosim.loop.observers import F2, Recorder
from cosim.studies.search_objects import built_once

#: The objects of the search scenario in this process, built once: ``(key, setup)``.
_BUILT: dict = {}


def _objects(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int):
    """The plant, controller, reference and x(0) of the search scenario in this process (built once)."""
    return built_once(_BUILT, scenario, kind, horizon, search_seed, close)


def close() -> None:
    """Free this process's FMU instance (the workers' go with their process)."""
    s = _BUILT.pop("setup", None)
    _BUILT.pop("key", None)
    for plant in _BUILT.pop("extra", []):
        plant.close()
    if s is not None:
        s.plant.close()


def _plants(scenario: sc.Scenario, s, C: int) -> list:
    """``C`` instances of the scenario's FMU in this process: the set-up's plant and ``C − 1`` more (kept)."""
    from cosim.run.plant_setup import build_plant

    extra = _BUILT.setdefault("extra", [])
    while len(extra) < C - 1:
        extra.append(build_plant(scenario.plant, scenario.run.t0))
    return [s.plant, *extra[:C - 1]]


def block_cost(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int, thetas) -> np.ndarray:
    """``J`` (B,) of the candidates ``thetas`` (B, p): one block (module docstring), or one at a time."""
    from cosim.studies.fmu_blocks import batch_unfit, block_costs

    s = _objects(scenario, kind, horizon, search_seed)
    if batch_unfit(s.plant, s.controller):
        return np.array([candidate_cost(scenario, kind, horizon, search_seed, th) for th in thetas])
    r = scenario.replace(run__duration=horizon).run
    plants = _plants(scenario, s, thetas.shape[0])
    return block_costs(plants, s.controller, s.reference, s.x0, thetas, r.t0, r.step, r.n_steps)


def candidate_cost(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int, theta0) -> float:
    """``J`` of one candidate ``θ̂(0)`` (p,) through the compiled FMU loop (module docstring)."""
    from cosim.loop.fmu_fast import fmu_reason, try_fmu_compiled

    s = _objects(scenario, kind, horizon, search_seed)
    r = scenario.replace(run__duration=horizon).run
    n_steps = r.n_steps
    rec = Recorder.for_cost(n_steps, scenario.plant.n, r.step, s.plant, s.controller)
    why = fmu_reason(s.plant, s.controller, s.reference, [rec])
    if why:
        raise ConfigError(f"init-search on {_plant(scenario)}: the compiled FMU loop cannot run it ({why})")
    s.controller.reset(theta0)      # θ̂(0) of this candidate, kept by the controller for the loop's reset
    outcome = try_fmu_compiled(s.plant, s.controller, s.reference, r.t0, r.step, n_steps, [rec], s.x0)
    if outcome.status != TRUNCATED:
        return math.inf
    return r.step * rec.acc[F2]


def _task(shared, lo, hi, progress=None) -> np.ndarray:
    scenario, kind, horizon, search_seed, thetas = shared
    return block_cost(scenario, kind, horizon, search_seed, thetas[lo:hi])


def check_fmu_search(scenario: sc.Scenario) -> None:
    """A one-line error unless the FMU plant outputs its drift (J needs the true f)."""
    if not scenario.plant.drift:
        raise ConfigError(f"init-search on {_plant(scenario)}: needs [plant] drift, the FMU outputs giving "
                          "the true f(x) (J = ∫‖f(x) − Φ̂‖² dt)")


def _plant(scenario: sc.Scenario) -> str:
    """``FMU <path>`` or ``SSP system <path>``: the plant named in the search's messages."""
    p = scenario.plant
    return f"SSP system {p.system_file}" if p.kind == "ssp" else f"FMU {p.fmu}"


def fmu_costs(scenario: sc.Scenario, kind: str, thetas: np.ndarray, horizon: float, search_seed: int,
              workers: int = 1, progress=None, block: int | None = None) -> np.ndarray:
    """``J`` (C,) of every row of ``thetas`` (C, p) on the FMU search scenario; NaN where not scored (a stop).

    ``scenario`` without ``init`` files (:func:`cosim.studies.init_search.without_init`).

    ``workers`` processes (one: in this process); ``block`` candidates per task
    (:func:`cosim.studies.init_search.search` passes its ``block_size``; the
    result does not depend on it); ``progress(done, total)`` as tasks finish.
    """
    check_fmu_search(scenario)
    C = thetas.shape[0]
    size = block or min(64, -(-C // max(1, workers)))
    tasks = [(lo, min(C, lo + size)) for lo in range(0, C, size)]
    costs = np.full(C, np.nan)
    shared = (scenario, kind, horizon, search_seed, thetas)
    if workers <= 1:
        from cosim.run.pool import costs_in_process

        costs_in_process(_task, shared, tasks, costs, progress, close)
        return costs
    crashed = _in_workers(shared, tasks, costs, workers, progress)
    if crashed and not stop.requested():      # one at a time: a crash then costs only its candidate
        _in_workers(shared, [(i, i + 1) for lo, hi in crashed for i in range(lo, hi)], costs, workers, None)
    return costs


def _in_workers(shared, tasks, costs, workers: int, progress) -> list:
    """Run ``tasks`` ((lo, hi) rows) in worker processes into ``costs``; the crashed tasks (their rows inf)."""
    from cosim.run.pool import costs_in_workers

    return costs_in_workers(_task, shared, tasks, costs, workers, progress, _crashed)


def _crashed(res, lo: int, hi: int) -> bool:
    """A crashed task (the FMU killed its worker) costs inf; any other failure fails the search."""
    if res.status == "crashed":
        return True
    raise (ConfigError if res.error_type == "config" else RunError)(res.message.strip().splitlines()[-1])
