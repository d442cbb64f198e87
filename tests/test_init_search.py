"""Monte Carlo initialisation: the batched costs are the ordinary closed loop's, the search is
reproducible whatever the parallelism, and initialisation files round-trip and are validated."""

import math

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError, RunError
from cosim.storage.init_files import read_init, save_init
from cosim.studies.init_search import (DEFAULT_SEARCH_SEED, draw_candidates, evaluate, format_summary, scenario_hash,
                                       search, search_problem)
from cosim.loop.master import simulate
from cosim.loop.search_lanes import serial_costs
from cosim.loop.observers import F2, Recorder
from cosim.loop.recording import RecordingPlan
from cosim.run.build import load_init_for, setup

SEED = DEFAULT_SEARCH_SEED


def ordinary_cost(scen, kind, theta0, seed=SEED):
    """``J`` of one candidate through the ordinary objects: generic master + Recorder."""
    s = setup(scen, seed, kind)
    s.controller.reset(theta0)
    r = scen.run
    rec = Recorder(RecordingPlan(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from), drift=s.plant.drift)
    outcome = simulate(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0)
    s.plant.close()
    if outcome.status == "failed":
        return math.inf, math.inf
    return rec.acc[F2] * r.step, rec.metrics()["rms_f"] ** 2 * r.n_steps * r.step


def batched_vs_ordinary(scen, kind, n, block=4, theta_scale=1.0):
    thetas = draw_candidates(scen, kind, n, SEED) * theta_scale
    problem = search_problem(scen, kind, scen.run.duration, SEED)
    costs = evaluate(problem, thetas, block=block)
    assert np.array_equal(costs, serial_costs(thetas, problem))      # tests/test_search_batch.py: every case
    for i in range(n):
        j_acc, j_rms = ordinary_cost(scen, kind, thetas[i])
        assert costs[i] == pytest.approx(j_acc, rel=1e-9), i
        assert costs[i] == pytest.approx(j_rms, rel=1e-9), i
    return costs


KAN_CASES = {
    "paper": {},
    # θ̄ below ‖θ̂(0)‖ ≈ 1.4: projection and rescale from the first step (the exact-norm path)
    "on-ball": {"controller__theta_bar": 1.2},
    # reaching the ball from inside, leaving it and coming back (the norm estimates cross the band)
    "reaches-ball": {"controller__theta_bar": 3.5, "run__duration": 6.0},
    "euler-substeps-per-component": {"plant__integrator": "euler", "plant__n_substeps": 2,
                                     "reference": sc.ReferenceConfig(per_component=True, offset=0.2)},
    # k = 2 (no closed form) and a narrow first grid (states off the grid): local_basis in the batch
    "quadratic-narrow-grid": {"controller__lbkan": sc.KANConfig(widths=(4, 3, 4), grid_size=4, spline_order=2,
                                                                grid_ranges=((-1.0, 1.0), (-0.5, 0.5)))},
}


@pytest.mark.parametrize("case", list(KAN_CASES), ids=list(KAN_CASES))
def test_batched_kan_cost_equals_ordinary(case):
    scen = sc.Scenario().replace(**{"run__duration": 1.5, **KAN_CASES[case]})
    batched_vs_ordinary(scen, "lbkan", 5)          # two blocks of 4, the second padded


def test_batched_kan_cost_equals_ordinary_outside_ball():
    # Candidates starting outside the ball are rescaled at the first step.
    scen = sc.Scenario().replace(run__duration=1.0, controller__theta_bar=2.0)
    batched_vs_ordinary(scen, "lbkan", 3, theta_scale=3.0)


@pytest.mark.parametrize("kind", ["lbdnn", "lblstm"])
def test_dnn_lstm_cost_equals_ordinary(kind):
    batched_vs_ordinary(sc.Scenario().replace(run__duration=1.0), kind, 3, block=2)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_diverged_candidates_cost_inf():
    # k_e h = 50: the sampled loop is unstable (as in test_fastpath).
    scen = sc.Scenario().replace(run__step=0.5, run__duration=200.0, controller__k_e=100.0)
    costs = evaluate(search_problem(scen, "lbkan", 200.0, SEED), draw_candidates(scen, "lbkan", 2, SEED), block=2)
    assert np.all(np.isinf(costs))
    assert ordinary_cost(scen, "lbkan", draw_candidates(scen, "lbkan", 1, SEED)[0])[0] == math.inf
    with pytest.raises(RunError, match="diverged"):
        search(scen, "lbkan", 2, 200.0)


def test_best_candidate_has_lowest_cost():
    scen = sc.Scenario()
    seen = []
    r = search(scen, "lbkan", 12, 0.5, progress=lambda done, total: seen.append((done, total)), block=8, exact=True)
    assert r.cost == r.costs.min() and r.index == int(np.argmin(r.costs))
    assert np.array_equal(r.theta0, draw_candidates(scen, "lbkan", 12, SEED)[r.index])
    assert seen[-1] == (12, 12)
    assert r.scenario_hash == scenario_hash(scen.replace(run__seed=7, controller__kind="lbdnn"))
    text = format_summary(r)
    assert f"candidate {r.index}" in text and "median" in text


def test_candidates_do_not_depend_on_count_or_kind_order():
    scen = sc.Scenario()
    assert np.array_equal(draw_candidates(scen, "lbkan", 10, 5)[:4], draw_candidates(scen, "lbkan", 4, 5))
    assert not np.array_equal(draw_candidates(scen, "lbkan", 2, 5), draw_candidates(scen, "lbkan", 2, 6))


def test_search_seed_must_not_be_an_evaluation_seed():
    with pytest.raises(ConfigError, match="evaluation seeds"):
        search(sc.Scenario(), "lbkan", 2, 0.1, search_seed=3, eval_seeds=range(0, 20))
    with pytest.raises(ConfigError, match="no parameters"):
        search(sc.Scenario(), "lqr", 2, 0.1)


@pytest.fixture(scope="module")
def kan_result():
    return search(sc.Scenario(), "lbkan", 4, 0.05)


def test_init_file_round_trip(tmp_path, kan_result):
    path = tmp_path / "sub" / "init.kan"             # any name: nothing appended
    save_init(path, kan_result)
    assert path.is_file() and not list(path.parent.glob("*.part"))
    back = read_init(path)
    for field in ("cost", "index", "kind", "architecture", "scenario_hash", "search_seed", "candidates",
                  "horizon", "init_range", "step", "scenario_toml"):
        assert getattr(back, field) == getattr(kan_result, field), field
    assert np.array_equal(back.costs, kan_result.costs)
    theta0 = load_init_for(path, sc.Scenario(), "lbkan")
    assert np.array_equal(theta0, kan_result.theta0)
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == "lbkan-fmu init"


def test_init_file_errors(tmp_path, kan_result):
    path = tmp_path / "init.npz"
    save_init(path, kan_result)
    with pytest.raises(ConfigError, match=r"init\.npz: initialisation is for lbkan \[4, 6, 4, 4\] \(576 "
                                          r"parameters\), the scenario's lbdnn is \[4, 5, 5, 5, 4\] \(109\)"):
        load_init_for(path, sc.Scenario(), "lbdnn")
    wider = sc.Scenario().replace(controller__lbkan=sc.KANConfig(widths=(4, 8, 4),
                                                               grid_ranges=((-8.0, 8.0), (-2.0, 2.0))))
    with pytest.raises(ConfigError, match=r"for lbkan \[4, 6, 4, 4\] .*the scenario's lbkan is \[4, 8, 4\]"):
        load_init_for(path, wider, "lbkan")
    finer = sc.Scenario().replace(controller__lbkan=sc.KANConfig(grid_size=7))
    with pytest.raises(ConfigError, match=r"grid_size 5.*grid_size 7"):
        load_init_for(path, finer, "lbkan")
    with pytest.raises(ConfigError, match=r"missing\.npz: initialisation file not found"):
        load_init_for(tmp_path / "missing.npz", sc.Scenario(), "lbkan")
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(ConfigError, match=r"junk\.npz: not an lbkan-fmu initialisation file"):
        load_init_for(junk, sc.Scenario(), "lbkan")
    other = tmp_path / "other.npz"
    np.savez(other, theta0=np.zeros(576))
    with pytest.raises(ConfigError, match=r"other\.npz: not an lbkan-fmu initialisation file"):
        load_init_for(other, sc.Scenario(), "lbkan")
    with pytest.raises(ConfigError, match="not an lbkan-fmu initialisation file"):
        load_init_for(tmp_path, sc.Scenario(), "lbkan")


def test_scenario_init_files_neither_recurse_nor_change_the_search(tmp_path, kan_result):
    import dataclasses

    if not hasattr(sc.KANConfig(), "init"):
        pytest.skip("scenarios have no [controller.<network>] init")
    path = tmp_path / "init.npz"
    save_init(path, kan_result)
    with_file = sc.Scenario().replace(controller__lbkan=dataclasses.replace(sc.KANConfig(), init=str(path)))
    assert np.array_equal(load_init_for(path, with_file, "lbkan"), kan_result.theta0)
    # a search on a scenario naming a file it has yet to write
    later = sc.Scenario().replace(controller__lbkan=dataclasses.replace(sc.KANConfig(), init=str(tmp_path / "x")))
    again = search(later, "lbkan", 4, 0.05)
    assert np.array_equal(again.costs, kan_result.costs) and again.scenario_hash == kan_result.scenario_hash
