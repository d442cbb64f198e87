"""Screen with vectorised math, decide with the exact loop (:mod:`cosim.studies.screening`).

The screening J of every candidate is within the stated δ of its exact J; the screened search's
winner and its J are the exact search's bit for bit (three search seeds, each network); the init
file marks the screening J and records the exact ones; ``run`` from the file gives the winner's J
bit for bit; ``--exact`` and an FMU plant's search keep every J exact.
"""

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.loop.observers import F2
from cosim.loop.screen_lanes import screen_costs_of_block
from cosim.loop.search_lanes import serial_costs
from cosim.run.runner import execute
from cosim.storage.init_files import read_init, save_init
from cosim.studies.init_search import draw_candidates, evaluate, format_summary, search, search_problem
from cosim.studies.screening import DELTAS, verify_set

SEEDS = (1_000_000, 1_000_001, 1_000_002)
SCEN = sc.Scenario()


def relative(screen, exact):
    both = np.isfinite(screen) & np.isfinite(exact)
    assert np.array_equal(np.isinf(screen), np.isinf(exact))       # they diverge together
    return np.abs(screen[both] / exact[both] - 1.0)


@pytest.mark.parametrize("kind, candidates, horizon", [("lbkan", 100, 30.0), ("lbdnn", 100, 10.0),
                                                       ("lblstm", 100, 10.0)])
def test_every_candidate_of_a_100_candidate_search_is_within_delta(kind, candidates, horizon):
    problem = search_problem(SCEN, kind, horizon, SEEDS[0])
    thetas = draw_candidates(SCEN, kind, candidates, SEEDS[0])
    screen = evaluate(problem, thetas, workers=2, costs=screen_costs_of_block)
    exact = evaluate(problem, thetas, workers=2)
    rel = relative(screen, exact)
    assert rel.size == candidates and rel.max() <= DELTAS[kind], rel.max()
    assert not np.array_equal(screen, exact)            # the screening loop is another computation


@pytest.mark.parametrize("kind", ["lbkan", "lbdnn", "lblstm"])
@pytest.mark.parametrize("seed", SEEDS)
def test_the_winner_and_its_j_are_the_exact_searchs(kind, seed):
    exact = search(SCEN, kind, 64, 4.0, seed, workers=2, exact=True)
    screened = search(SCEN, kind, 64, 4.0, seed, workers=2)
    assert screened.screened and not exact.screened and exact.verified.size == 0
    assert screened.index == exact.index and screened.cost == exact.cost
    assert np.array_equal(screened.theta0, exact.theta0)
    assert screened.verified.size >= 16 and exact.index in screened.verified
    assert np.array_equal(screened.verified_costs, exact.costs[screened.verified])     # the exact J, bit for bit
    assert np.all(relative(screened.costs, exact.costs) <= DELTAS[kind])


def test_verify_set_takes_the_near_ties_and_at_least_k():
    d = 1e-2
    screen = np.array([5.0, 1.0, np.inf, 1.0 + d, 1.0 + 3 * d, 2.0, 3.0])
    assert verify_set(screen, 1, d).tolist() == [1, 3]            # within (1 + 2δ) of the best
    assert verify_set(screen, 3, d).tolist() == [1, 3, 4]
    assert verify_set(screen, 7, d).tolist() == list(range(7))     # the diverged one only to make up K
    assert verify_set(np.full(3, np.inf), 2, d).tolist() == [0, 1]


def test_every_network_states_its_delta():
    from lbkan_fmu import registry

    assert set(DELTAS) == set(registry.networks()) and all(0.0 < DELTAS[k] < 0.1 for k in DELTAS)


def test_the_init_file_records_the_exact_winner_and_run_gives_its_j(tmp_path):
    res = search(SCEN, "lbkan", 40, 2.0, SEEDS[1], workers=2, verify=5)
    assert res.verified.size >= 5 and res.cost == res.verified_costs[list(res.verified).index(res.index)]
    path = tmp_path / "init.npz"
    save_init(path, res)
    back = read_init(path)
    assert back.screened and np.array_equal(back.verified, res.verified)
    assert np.array_equal(back.verified_costs, res.verified_costs) and np.array_equal(back.costs, res.costs)
    with np.load(path, allow_pickle=False) as z:
        assert str(z["costs_kind"]) == "screening"
    assert "re-scored by the exact loop" in format_summary(res) and "J screen" in format_summary(res)
    scen = SCEN.replace(controller__lbkan=sc.KANConfig(init=str(path)), run__duration=2.0)
    summary, rec, _, _ = execute(scen, SEEDS[1], kind="lbkan")
    assert summary["loop"] == "fused"
    assert scen.run.step * rec.acc[F2] == res.cost                   # J = h Σ ‖f − Φ̂‖², bit for bit


def test_exact_is_todays_search_and_an_old_file_reads_as_exact(tmp_path):
    exact = search(SCEN, "lbkan", 12, 0.5, workers=1, exact=True, block=8)
    problem = search_problem(SCEN, "lbkan", 0.5, SEEDS[0])
    assert np.array_equal(exact.costs, serial_costs(draw_candidates(SCEN, "lbkan", 12, SEEDS[0]), problem))
    assert exact.cost == exact.costs.min() and exact.index == int(np.argmin(exact.costs))
    path = tmp_path / "old.npz"
    save_init(path, exact)
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files if k not in ("costs_kind", "verified_index", "verified_costs")}
    np.savez(path, **entries)                              # a file written before screening
    back = read_init(path)
    assert not back.screened and back.verified.size == 0 and back.cost == exact.cost
    np.savez(path, **entries, costs_kind=np.str_("rough"))
    with pytest.raises(ConfigError, match=r"old\.npz: damaged initialisation file \(costs_kind"):
        read_init(path)
