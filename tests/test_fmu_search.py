"""init-search on an FMU plant (cosim/studies/fmu_search.py): the built-in search's costs, over worker processes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.studies import fmu_search
from cosim.studies.fmu_blocks import batch_unfit
from cosim.studies.init_search import DEFAULT_SEARCH_SEED as SEED, draw_candidates, search
from tests.scenario_text import paper_fmu


def _fmu_scenario(tmp_path, fmu, drift=True, start="") -> sc.Scenario:
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu, 1.0, drift=drift) + f"[plant.start_values]\n{start}")
    return sc.load(path)


def _one_at_a_time(scen, thetas, horizon):
    """Today's reference: each candidate alone through the compiled single-candidate FMU loop."""
    try:
        return np.array([fmu_search.candidate_cost(scen, "lbkan", horizon, SEED, th) for th in thetas])
    finally:
        fmu_search.close()


def test_the_paper_fmu_gives_the_builtin_plants_costs(fmu_dir, tmp_path):
    # The project's FMU integrates the paper plant with the same RK4 as the built-in one, so the
    # costs agree (to 1e-9 relative: the C and the numba arithmetic are not asked to be the same).
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"])
    fmu = search(scen, "lbkan", 8, 1.0, workers=2)
    builtin = search(sc.Scenario(), "lbkan", 8, 1.0, workers=1, exact=True)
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


@pytest.mark.parametrize("fmu", ["four_state_fmi2", "four_state_fmi3"])
def test_blocks_give_each_candidate_its_one_at_a_time_cost(fmu_dir, tmp_path, fmu):
    # 12 candidates in blocks of 5 (three blocks, the last one short), C instances of the FMU per
    # process: bit for bit the single-candidate loop's J, and the built-in plant's (same RK4).
    scen = _fmu_scenario(tmp_path, fmu_dir[fmu])
    s = fmu_search._objects(scen, "lbkan", 0.5, SEED)
    assert batch_unfit(s.plant, s.controller) == ""
    one = _one_at_a_time(scen, draw_candidates(scen, "lbkan", 12, SEED), 0.5)
    blocks = search(scen, "lbkan", 12, 0.5, workers=1, block=5)
    assert np.all(np.isfinite(one)) and np.array_equal(blocks.costs, one)
    assert np.array_equal(blocks.costs, search(sc.Scenario(), "lbkan", 12, 0.5, workers=1, block=5, exact=True).costs)
    if fmu == "four_state_fmi2":       # workers and block size change nothing
        assert np.array_equal(search(scen, "lbkan", 12, 0.5, workers=2, block=4).costs, one)


def test_blocks_measure_the_mapped_state_as_one_at_a_time(fmu_dir, tmp_path):
    # x = 2 y + 0.5 and f_x = 2 f_y: the blocks' lanes map each FMU's outputs as the single-candidate
    # loop does (which tests/test_fmu_compiled.py holds to the generic loop), bit for bit.
    path = tmp_path / "m.toml"
    path.write_text(paper_fmu(fmu_dir["four_state_fmi2"], 1.0) + "state_scale = [2.0]\nstate_offset = [0.5]\n")
    scen = sc.load(path)
    one = _one_at_a_time(scen, draw_candidates(scen, "lbkan", 6, SEED), 0.5)
    blocks = search(scen, "lbkan", 6, 0.5, workers=1, block=4)
    assert np.all(np.isfinite(one)) and np.array_equal(blocks.costs, one)
    unmapped = search(_fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"]), "lbkan", 6, 0.5, workers=1, block=4)
    assert not np.any(blocks.costs == unmapped.costs)        # the map is applied


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_diverging_lane_costs_inf_and_leaves_the_others_alone(fmu_dir, tmp_path):
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"])
    thetas = draw_candidates(scen, "lbkan", 4, SEED)
    thetas[1] *= 1e200          # a huge θ̂(0): the state overflows
    thetas[2, 0] = np.nan       # a non-finite u at the first step
    try:
        costs = fmu_search.block_cost(scen, "lbkan", 0.5, SEED, thetas)
    finally:
        fmu_search.close()
    assert math.isinf(costs[1]) and math.isinf(costs[2]) and np.all(np.isfinite(costs[[0, 3]]))
    assert np.array_equal(costs, _one_at_a_time(scen, thetas, 0.5))


@pytest.mark.parametrize("mode", [1, 2, 3])        # Discard, Error, Fatal from doStep at t = 0.25
def test_a_failing_fmu_costs_inf_in_every_block_as_one_at_a_time(fmu_dir, tmp_path, mode):
    # Each block's instances are reset (a failed one instantiated again) and fail again the same way.
    scen = _fmu_scenario(tmp_path, fmu_dir["faulty_fmi2"], start=f"fault_mode = {mode}\nfault_time = 0.25\n")
    thetas = draw_candidates(scen, "lbkan", 4, SEED)
    try:
        costs = fmu_search.fmu_costs(scen, "lbkan", thetas, 0.5, SEED, workers=1, block=2)
    finally:
        fmu_search.close()
    assert np.all(np.isinf(costs)) and np.array_equal(costs, _one_at_a_time(scen, thetas, 0.5))
    late = _fmu_scenario(tmp_path, fmu_dir["faulty_fmi2"], start=f"fault_mode = {mode}\nfault_time = 5.0\n")
    costs = fmu_search.fmu_costs(late, "lbkan", thetas, 0.5, SEED, workers=1, block=2)
    assert np.all(np.isfinite(costs)) and np.array_equal(costs, _one_at_a_time(late, thetas, 0.5))
