"""The objects of a search scenario, built once per process, ``h`` checked as a run checks it.

The searches that score each candidate by a closed loop of the search
scenario (:mod:`cosim.studies.actuated_search` on the built-in plant with
limits, :mod:`cosim.studies.fmu_search` on an FMU plant) build that
scenario's plant, controller, reference and ``x(0)`` once in each process
and reuse them for every candidate; their loops take the scenario's ``h``, so
the controller's copy of it is checked here (:func:`cosim.loop.step_size.check_step`),
as :func:`cosim.run.runner.execute` checks a run's.
"""

from __future__ import annotations

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.loop.step_size import check_step


def built_once(cache: dict, scenario: sc.Scenario, kind: str, horizon: float, search_seed: int, release=None):
    """The :class:`cosim.run.build.RunSetup` of the search scenario (``horizon`` s, ``search_seed``), kept in
    ``cache`` (``"key"``, ``"setup"``) and built again only when one of them changes.

    ``release()`` frees the previous objects before a rebuild (an FMU instance);
    objects refused by the step check are closed, never kept.
    """
    from cosim.run.build import setup

    key = (sc.dumps(scenario), kind, horizon, search_seed)
    if cache.get("key") != key:
        if release is not None:
            release()
        built = setup(scenario.replace(run__duration=horizon), search_seed, kind)
        try:
            check_step(scenario.run.step, built.controller)     # the search owns h, as a run does
        except ConfigError:
            built.plant.close()
            raise
        cache["setup"], cache["key"] = built, key
    return cache["setup"]
