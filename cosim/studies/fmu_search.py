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

An FMU instance is not thread-safe, so the candidates go to worker
processes (:func:`cosim.run.pool.run_chunked`), each building its own plant
once and scoring the candidates it is handed; candidate ``i`` is row ``i`` of
the draw whatever the worker count.  A worker that crashes (the FMU killed
its process) costs only the candidate it was on (``J = inf``).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.config import scenario as sc
from cosim.errors import ConfigError, RunError
from cosim.loop import stop
from cosim.loop.master import TRUNCATED
from cosim.loop.observers import F2, Recorder

#: The objects of the search scenario in this process, built once: ``(key, setup)``.
_BUILT: dict = {}


def _objects(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int):
    """The plant, controller, reference and x(0) of the search scenario in this process (built once)."""
    from cosim.run.runner import setup

    key = (sc.dumps(scenario), kind, horizon, search_seed)
    if _BUILT.get("key") != key:
        close()
        _BUILT["setup"] = setup(scenario.replace(run__duration=horizon), search_seed, kind)
        _BUILT["key"] = key
    return _BUILT["setup"]


def close() -> None:
    """Free this process's FMU instance (the workers' go with their process)."""
    s = _BUILT.pop("setup", None)
    _BUILT.pop("key", None)
    if s is not None:
        s.plant.close()


def candidate_cost(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int, theta0) -> float:
    """``J`` of one candidate ``θ̂(0)`` (p,) through the compiled FMU loop (module docstring)."""
    from cosim.loop.fmu_fast import fmu_reason, try_fmu_compiled

    s = _objects(scenario, kind, horizon, search_seed)
    r = scenario.replace(run__duration=horizon).run
    n_steps = r.n_steps
    sample = s.controller.sample
    rec = Recorder(n_steps, n_steps, scenario.plant.n, r.step, horizon, drift=s.plant.drift,
                   snapshot_every=n_steps, n_params=sample.theta.size, n_nodes=sample.node_ranges.shape[1],
                   n_u=len(s.plant.input_names))
    why = fmu_reason(s.plant, s.controller, s.reference, [rec])
    if why:
        raise ConfigError(f"init-search on FMU {scenario.plant.fmu}: the compiled FMU loop cannot run it ({why})")
    s.controller.reset(theta0)      # θ̂(0) of this candidate, kept by the controller for the loop's reset
    outcome = try_fmu_compiled(s.plant, s.controller, s.reference, r.t0, r.step, n_steps, [rec], s.x0)
    if outcome.status != TRUNCATED:
        return math.inf
    return r.step * rec.acc[F2]


def _task(shared, i, progress=None) -> float:
    scenario, kind, horizon, search_seed, thetas = shared
    return candidate_cost(scenario, kind, horizon, search_seed, thetas[i])


def check_fmu_search(scenario: sc.Scenario) -> None:
    """A one-line error unless the FMU plant outputs its drift (J needs the true f)."""
    if not scenario.plant.drift:
        raise ConfigError(f"init-search on FMU {scenario.plant.fmu}: needs [plant] drift, the FMU outputs giving "
                          "the true f(x) (J = ∫‖f(x) − Φ̂‖² dt)")


def fmu_costs(scenario: sc.Scenario, kind: str, thetas: np.ndarray, horizon: float, search_seed: int,
              workers: int = 1, progress=None) -> np.ndarray:
    """``J`` (C,) of every row of ``thetas`` (C, p) on the FMU search scenario; NaN where not scored (a stop).

    ``scenario`` without ``init`` files (:func:`cosim.studies.init_search.without_init`).

    ``workers`` processes (one: in this process); ``progress(done, total)`` as candidates finish.
    """
    check_fmu_search(scenario)
    C = thetas.shape[0]
    costs = np.full(C, np.nan)
    if workers <= 1:
        try:
            for i in range(C):
                if stop.requested():
                    break
                costs[i] = candidate_cost(scenario, kind, horizon, search_seed, thetas[i])
                if progress is not None:
                    progress(i + 1, C)
        finally:
            close()
        return costs
    from cosim.run.pool import run_chunked

    done = 0
    results = run_chunked(_task, (scenario, kind, horizon, search_seed, thetas), [(i,) for i in range(C)],
                          min(workers, C))
    try:
        for i, res in results:
            if res.status == "ok":
                costs[i] = res.value
            elif res.status == "crashed":       # the FMU killed its worker: this candidate only
                costs[i] = math.inf
            else:
                raise (ConfigError if res.error_type == "config" else RunError)(res.message.strip().splitlines()[-1])
            done += 1
            if progress is not None:
                progress(done, C)
            if stop.requested():
                break
    finally:
        results.close()
    return costs
