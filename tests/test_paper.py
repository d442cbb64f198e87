"""The paper scenario, five seeds, 100 s, no Monte Carlo initialisation (issue: core)."""

import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_paper_scenario_metrics_in_expected_band(seed):
    summary, _, outcome, _ = execute(sc.Scenario(), seed)
    assert outcome.status == "truncated" and outcome.steps == 100_000
    assert 0.15 <= summary["rms_e"] <= 0.35
    assert 0.7 <= summary["rms_f"] <= 1.8
    assert summary["theta_norm_max"] <= 5.0 * (1 + 1e-15)
