"""The paper scenario, five seeds, 100 s, no Monte Carlo initialisation (issue: core).

Each seed's metrics within ±5 % of what that seed gives (README, "The paper scenario, five
seeds"): a change that moves a run's result by more fails here, while the bands leave room
for floating-point reordering (another BLAS, another compiler).
"""

import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute

#: Per seed: rms_e, rms_f, rms_e (t ≥ 10 s), rms_f (t ≥ 10 s) as the README prints them.
SEEDS = {
    0: (0.2394, 1.1260, 0.0864, 0.9847),
    1: (0.1830, 1.0867, 0.0845, 0.9738),
    2: (0.2214, 1.1104, 0.0830, 0.9499),
    3: (0.1610, 0.9964, 0.0698, 0.7910),
    4: (0.2682, 1.7514, 0.1401, 1.6621),
}
BAND = 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", sorted(SEEDS))
def test_paper_scenario_metrics_in_expected_band(seed):
    summary, _, outcome, _ = execute(sc.Scenario(), seed)
    assert outcome.status == "truncated" and outcome.steps == 100_000
    for key, want in zip(("rms_e", "rms_f", "rms_e_ss", "rms_f_ss"), SEEDS[seed]):
        assert summary[key] == pytest.approx(want, rel=BAND), key
    assert summary["theta_norm_max"] <= 5.0 * (1 + 1e-15)
