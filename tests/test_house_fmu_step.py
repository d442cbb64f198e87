"""The searches own ``h`` as a run does (issue 30, point 4): a controller built with another step is refused.

``execute`` checks every holder of the step once (``tests/test_h9_one_step.py``);
the init searches build their scenario's objects themselves
(:func:`cosim.studies.actuated_search.candidate_cost`,
:func:`cosim.studies.fmu_search.candidate_cost`) and run a loop with the
scenario's ``h``, so they check the controller's copy against it when they
build it.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.run import build
from cosim.studies import actuated_search, fmu_search
from cosim.studies.init_search import DEFAULT_SEARCH_SEED as SEED
from tests.scenario_text import paper_fmu

H = 0.001
LIMITED = sc.from_dict({"run": {"duration": 0.05, "step": H, "steady_from": 0.0},
                        "plant": {"u_min": [-2.0], "u_max": [2.0]}})


def _built_with_another_step(monkeypatch):
    """``build.setup`` whose controller (the one behind an input map or limits too) holds ``dt = 2 h``."""
    real, built = build.setup, []

    def setup(*args, **kw):
        s = real(*args, **kw)
        getattr(s.controller, "inner", s.controller).dt = 2 * H
        built.append(s)
        return s

    monkeypatch.setattr(build, "setup", setup)
    return built


def test_the_actuated_search_refuses_a_controller_holding_another_step(monkeypatch):
    _built_with_another_step(monkeypatch)
    theta0 = np.zeros(build.setup(LIMITED, SEED).controller.get_params().size)
    try:
        with pytest.raises(ConfigError, match=r"the run's step h = 0\.001 s but LyapunovController\.dt = 0\.002 s"):
            actuated_search.candidate_cost(LIMITED, "lbkan", 0.05, SEED, theta0)
        assert "setup" not in actuated_search._BUILT      # nothing half-built kept for the next candidate
    finally:
        actuated_search._BUILT.clear()


def test_the_actuated_search_with_the_runs_step_scores_the_candidate():
    s = build.setup(LIMITED, SEED)
    try:
        cost = actuated_search.candidate_cost(LIMITED, "lbkan", 0.05, SEED, s.controller.get_params())
    finally:
        actuated_search._BUILT.clear()
    assert np.isfinite(cost) and cost > 0.0


def test_the_fmu_search_refuses_a_controller_holding_another_step(monkeypatch, fmu_dir, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu_dir["four_state_fmi2"], 0.05) + "[plant.start_values]\n")
    scen = sc.load(path)
    built = _built_with_another_step(monkeypatch)
    try:
        with pytest.raises(ConfigError, match=r"the run's step h = 0\.001 s but LyapunovController\.dt = 0\.002 s"):
            fmu_search.candidate_cost(scen, "lbkan", 0.05, SEED, np.zeros(576))
        assert built and built[-1].plant._closed        # the FMU instance was freed
    finally:
        fmu_search.close()
