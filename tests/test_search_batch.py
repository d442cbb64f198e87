"""The batched search kernels: every lane of a block gives bit for bit the cost of the per-candidate loop.

``serial_costs`` (:mod:`cosim.loop.search_lanes`) runs one candidate after the other through the
per-sample kernels of ``lb_step`` (the fused loop's; ``tests/test_init_search.py`` checks it
against the generic master).  The blocks of every network — KAN, DNN, LSTM — must give the same
doubles: in the plain paper scenario, on the projection ball from the first step, reaching the
ball from inside, with Euler substeps, with some lanes of a block diverging, whatever the block
size and the worker count.
"""

import warnings

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.loop.master import simulate
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.search_lanes import serial_costs
from cosim.run.build import setup
from cosim.studies.init_search import DEFAULT_SEARCH_SEED, draw_candidates, evaluate, search, search_problem
from lbkan_fmu.networks.kan_batch_norm import NEAR, V_ERR, V_N2, kan_batch_norm_sync
from lbkan_fmu.law import dot

SEED = DEFAULT_SEARCH_SEED
KINDS = ("lbkan", "lbdnn", "lblstm")

CASES = {
    "paper": ({}, None),
    # θ̄ below every ‖θ̂(0)‖ (≥ 0.55): rescaled at the first step, projection active throughout
    "on-ball": ({"controller__theta_bar": 0.5}, None),
    # half of the lanes start outside the ball, half inside, and those reach it later (checked below)
    "mixed-ball": ({"controller__theta_bar": 1.5, "run__duration": 3.0}, (1.0, 3.0, 1.0, 2.5, 1.2, 1.0)),
    "euler-substeps": ({"plant__integrator": "euler", "plant__n_substeps": 2}, None),
    # lanes 1 and 3 overflow within a few steps (no ball to stop them): J = inf beside finite lanes
    "some-diverge": ({"controller__theta_bar": 1e300}, (1.0, 1e160, 1.0, 1e160, 1.0, 1.0)),
}


def candidates(scen, kind, scales):
    thetas = draw_candidates(scen, kind, 6, SEED)
    return thetas if scales is None else thetas * np.asarray(scales)[:, None]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_block_cost_is_serial_cost_bit_for_bit(kind, case):
    changes, scales = CASES[case]
    scen = sc.Scenario().replace(**{"run__duration": 1.0, **changes})
    problem = search_problem(scen, kind, scen.run.duration, SEED)
    thetas = candidates(scen, kind, scales)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # the overflowing lanes
        reference = serial_costs(thetas, problem)
        for block in (4, 6):                                # two blocks, the second padded; one block
            assert np.array_equal(evaluate(problem, thetas, block=block), reference), block
    if case == "some-diverge":
        assert np.isinf(reference[[1, 3]]).all() and np.isfinite(np.delete(reference, [1, 3])).all()
    else:
        assert np.isfinite(reference).all()


@pytest.mark.parametrize("kind", KINDS)
def test_mixed_ball_case_reaches_the_ball_from_inside(kind):
    # The case above is only a test of the near-ball path if a lane that starts inside the ball
    # (lane 0: ‖θ̂(0)‖ ≤ 1.42 < θ̄) gets onto it: the ordinary controller's largest ‖θ̂‖.
    changes, scales = CASES["mixed-ball"]
    scen = sc.Scenario().replace(**changes)
    theta0 = candidates(scen, kind, scales)[0]
    assert np.linalg.norm(theta0) < scen.controller.theta_bar
    s = setup(scen, SEED, kind)
    s.controller.reset(theta0)
    r = scen.run
    rec = Recorder(RecordingPlan(r.n_steps, r.record_every, scen.plant.n, r.step, r.steady_from), drift=s.plant.drift)
    simulate(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0)
    s.plant.close()
    assert rec.metrics()["theta_norm_max"] == pytest.approx(scen.controller.theta_bar, rel=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_search_independent_of_workers_and_blocks(kind):
    scen = sc.Scenario()
    one = search(scen, kind, 20, 0.3, workers=1, block=8)
    for workers, block in ((2, 8), (2, 32), (1, 3)):
        other = search(scen, kind, 20, 0.3, workers=workers, block=block)
        assert np.array_equal(one.costs, other.costs), (workers, block)
        assert other.index == one.index and np.array_equal(one.theta0, other.theta0)


def test_norm_estimate_bound_holds_where_it_decides():
    # The estimates are re-summed in another order than lb_step's dot; the bound they carry must
    # cover dot's value, and a lane is left to the estimate only below θ̄²(1 − NEAR) — far below
    # the relative difference any two summation orders of p terms can have (about p 2⁻⁵³).
    rng = np.random.default_rng(3)
    thT = rng.uniform(-1.0, 1.0, (576, 16)) * rng.uniform(0.0, 3.0, 16)
    vec = np.zeros((8, 16))
    kan_batch_norm_sync(thT, vec)
    for c in range(16):
        exact = dot(np.ascontiguousarray(thT[:, c]), np.ascontiguousarray(thT[:, c]))
        assert abs(vec[V_N2, c] - exact) <= vec[V_ERR, c]
        assert vec[V_ERR, c] <= 1e-11 * exact < NEAR * exact
