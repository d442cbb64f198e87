"""init-search on an FMU plant (cosim/studies/fmu_search.py): the built-in search's costs, over worker processes."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.studies.init_search import search
from tests.scenario_text import paper_fmu


def _fmu_scenario(tmp_path, fmu, drift=True) -> sc.Scenario:
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu, 1.0, drift=drift) + "[plant.start_values]\n")
    return sc.load(path)


def test_the_paper_fmu_gives_the_builtin_plants_costs(fmu_dir, tmp_path):
    # The project's FMU integrates the paper plant with the same RK4 as the built-in one, so the
    # costs agree (to 1e-9 relative: the C and the numba arithmetic are not asked to be the same).
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"])
    fmu = search(scen, "lbkan", 8, 1.0, workers=2)
    builtin = search(sc.Scenario(), "lbkan", 8, 1.0, workers=1)
    assert np.all(np.isfinite(fmu.costs))
    np.testing.assert_allclose(fmu.costs, builtin.costs, rtol=1e-9, atol=0)
    assert fmu.index == builtin.index and np.array_equal(fmu.theta0, builtin.theta0)
    # candidate i is row i whatever the workers: one process gives the very same costs
    one = search(scen, "lbkan", 8, 1.0, workers=1)
    assert np.array_equal(one.costs, fmu.costs)


def test_an_fmu_without_drift_outputs_is_a_one_line_error(fmu_dir, tmp_path):
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], drift=False)
    with pytest.raises(ConfigError, match=r"needs \[plant\] drift") as err:
        search(scen, "lbkan", 2, 1.0)
    assert "\n" not in str(err.value)
