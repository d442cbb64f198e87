"""The fused compiled loop gives the same numbers as the generic master, and runs where it should."""

import logging

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute


@pytest.mark.parametrize("changes", [
    {},
    {"plant__integrator": "euler"},
    {"reference": sc.ReferenceConfig(per_component=True, offset=0.3)},
    {"plant__n_substeps": 3, "run__record_every": 7, "run__steady_from": 0.5},
], ids=["paper", "euler", "per-component", "substeps"])
def test_fused_equals_generic(changes):
    scen = sc.Scenario().replace(run__duration=2.0, **changes)
    fast, rec_f, out_f, s_f = execute(scen, 4, fast=True)
    slow, rec_s, out_s, s_s = execute(scen, 4, fast=False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")     # the comparison is not generic vs generic
    assert (out_f.steps, out_f.status) == (out_s.steps, out_s.status)
    a, b = rec_f.arrays(), rec_s.arrays()
    assert a.keys() == b.keys()
    for key in a:
        assert np.allclose(a[key], b[key], rtol=1e-12, atol=1e-12), key
    sa, sb = rec_f.snapshots(), rec_s.snapshots()
    assert sa.keys() == sb.keys() == {"t", "theta", "eta_min", "eta_max"}
    for key in sa:
        assert np.allclose(sa[key], sb[key], rtol=1e-12, atol=1e-14), key
    for key in ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss", "theta_norm_max", "theta_norm_final"):
        assert fast[key] == pytest.approx(slow[key], rel=1e-12, nan_ok=True), key
    assert np.allclose(s_f.controller.get_params(), s_s.controller.get_params(), rtol=1e-12, atol=1e-14)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fused_detects_divergence():
    # k_e h = 50: the sampled loop is unstable; the run is failed, not silently continued.
    scen = sc.Scenario().replace(run__step=0.5, run__duration=500.0, controller__k_e=100.0)
    summary, rec, outcome, _ = execute(scen, 0, fast=True)
    slow, _, outcome_slow, _ = execute(scen, 0, fast=False)
    assert outcome.status == outcome_slow.status == "failed"
    assert outcome.steps == outcome_slow.steps < 1000


class Counter:
    """An extra observer: counts samples."""

    def __init__(self):
        self.n = 0

    def observe(self, k, t, x, xd, u, sample):
        self.n += 1

    def finish(self, steps, status):
        pass


def test_summary_names_the_loop_and_why_not_the_fused_one(caplog):
    scen = sc.Scenario().replace(run__duration=0.05)
    fused, *_ = execute(scen, 0)
    assert (fused["loop"], fused["loop_reason"]) == ("fused", "")
    lqr, *_ = execute(scen.replace(controller__kind="lqr"), 0)      # a linear rival: the fused loop too
    assert (lqr["loop"], lqr["loop_reason"]) == ("fused", "")
    held, *_ = execute(scen.replace(controller__kind="none"), 0)
    assert held["loop"] == "generic" and "ConstantInput has no compiled step" in held["loop_reason"]
    off, *_ = execute(scen, 0, fast=False)
    assert off["loop"] == "generic" and "fast=False" in off["loop_reason"]
    assert not caplog.records                  # expected generic runs are not logged
    counter = Counter()
    with caplog.at_level(logging.WARNING, logger="cosim.run.runner"):
        extra, *_ = execute(scen, 0, observers=[counter])
    assert extra["loop"] == "generic" and "Counter" in extra["loop_reason"] and counter.n == 50
    assert any("Counter" in r.getMessage() for r in caplog.records)
    assert extra["rms_f"] == pytest.approx(fused["rms_f"], rel=1e-12)
