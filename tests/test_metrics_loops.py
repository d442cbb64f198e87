"""The per-step metrics (steady error, control effort, total variation of u, time in saturation) in every loop.

Every loop accumulates them at every step with the one kernel
``cosim.loop.record_kernels.accumulate_step``
(the Recorder of the generic loop calls it compiled, in ``accumulate_sample``): the
compiled FMU loop gives them bit for bit (its rows are the generic loop's bit for bit), the fused
loop of the built-in plant to 1e-12 relative (its state agrees to that, as tests/test_fastpath.py
says).  A run recorded at every step (``[run] record_every = 1``) gives the independent check:
the figures from its ``timeseries.npz`` by plain numpy.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.companions import companion_arrays
from cosim.run.runner import execute
from tests.scenario_text import paper_fmu

#: Every per-step figure of the summary.
FIGURES = ("steady_error", "steady_error_per_state", "control_effort", "u_variation", "u_variation_per_input",
           "saturation_time", "saturation_time_per_input")


def numpy_figures(summary: dict, ts: dict, h: float, t0: float, steady_from: float) -> dict:
    """The figures from the rows of a run recorded at every step, by their definitions."""
    t, e, u = ts["t"], ts["e"], ts["u"]
    steady = np.abs(e[np.round((t - t0) / h) >= round(steady_from / h)]).max(axis=0)
    tv = np.abs(np.diff(u, axis=0)).sum(axis=0)
    clipped = ts.get("clipped", np.zeros(u.shape, bool))
    return {"steady_error": steady.max(), "steady_error_per_state": steady.tolist(),
            "control_effort": h * np.sum(u * u), "u_variation": tv.sum(), "u_variation_per_input": tv.tolist(),
            "saturation_time": h * np.count_nonzero(clipped.any(axis=1)),
            "saturation_time_per_input": (h * np.count_nonzero(clipped, axis=0)).tolist()}


def assert_figures(got: dict, want: dict, rel: float) -> None:
    for key in FIGURES:
        assert np.allclose(got[key], want[key], rtol=rel, atol=0), (key, got[key], want[key])


def run(scen, fast, kind=None):
    summary, rec, outcome, s = execute(scen, 3, fast=fast, kind=kind)
    return summary, {**rec.arrays(), **companion_arrays(rec)}


@pytest.mark.parametrize("changes", [{}, {"plant__n_substeps": 3, "run__record_every": 7}],
                         ids=["paper", "substeps-every-7"])
def test_fused_equals_generic_to_1e12(changes):
    scen = sc.Scenario().replace(run__duration=1.0, run__steady_from=0.4, **changes)
    (fast, _), (slow, _) = run(scen, True), run(scen, False)
    assert (fast["loop"], slow["loop"]) == ("fused", "generic")
    assert_figures(fast, slow, 1e-12)
    assert fast["control_effort"] > 0 and fast["u_variation"] > 0 and fast["saturation_time"] == 0.0


def test_the_figures_are_numpy_on_a_run_recorded_at_every_step():
    scen = sc.Scenario().replace(run__duration=1.0, run__steady_from=0.4, run__record_every=1)
    summary, ts = run(scen, True)
    assert ts["t"].size == scen.run.n_steps
    assert_figures(summary, numpy_figures(summary, ts, scen.run.step, 0.0, 0.4), 1e-12)


def test_decimated_rows_do_not_change_the_figures():
    # Accumulated at every step, not from the recorded rows: record_every changes the rows only.
    base = sc.Scenario().replace(run__duration=1.0, run__steady_from=0.4)
    every1, _ = run(base.replace(run__record_every=1), True)
    every9, ts9 = run(base.replace(run__record_every=9), True)
    assert_figures(every9, every1, 0.0)
    # ... which the rows of the decimated run do not give.
    assert np.abs(np.diff(ts9["u"], axis=0)).sum() < every1["u_variation"]


def test_limits_on_the_builtin_plant_give_the_time_in_saturation():
    scen = sc.Scenario().replace(run__duration=1.0, run__steady_from=0.4, run__record_every=1,
                                 plant__u_min=(-6.0,), plant__u_max=(6.0,))
    summary, ts = run(scen, True)
    assert summary["loop"] == "generic" and "clipped" in ts
    assert summary["saturation_time"] > 0.05 and summary["clipped_samples"] > 0
    assert summary["saturation_time"] == summary["clipped_samples"] * scen.run.step
    assert_figures(summary, numpy_figures(summary, ts, scen.run.step, 0.0, 0.4), 1e-12)
    assert np.abs(ts["u"]).max() <= 6.0


def test_an_empty_steady_window_gives_no_steady_error():
    summary, _ = run(sc.Scenario().replace(run__duration=0.2, run__steady_from=5.0), True)
    assert np.isnan(summary["steady_error"]) and all(np.isnan(summary["steady_error_per_state"]))
    assert summary["control_effort"] > 0


def _fmu_scenario(tmp_path, fmu, interface, plant=""):
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu, 1.0, interface=interface, record_every=1) + plant)
    return sc.load(path).replace(run__steady_from=0.4)


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_the_compiled_fmu_loop_gives_the_generic_figures_bit_for_bit(fmu_dir, tmp_path, interface):
    # With an input map and limits: u is the input applied (after the map, clipped), as recorded.
    plant = "input_scale = [0.5]\ninput_offset = [0.05]\nu_min = [-3.0]\nu_max = [3.0]\n"
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi2"], interface, plant)
    (fast, ts), (slow, _) = run(scen, True), run(scen, False)
    assert (fast["loop"], slow["loop"]) == ("fmu-compiled", "generic")
    assert_figures(fast, slow, 0.0)
    assert fast["saturation_time"] > 0
    assert_figures(fast, numpy_figures(fast, ts, scen.run.step, 0.0, 0.4), 1e-12)
    assert np.abs(ts["u"]).max() <= 3.0


def test_the_compiled_fmu_loop_without_limits(fmu_dir, tmp_path):
    scen = _fmu_scenario(tmp_path, fmu_dir["four_state_fmi3"], "cs")
    (fast, ts), (slow, _) = run(scen, True, "lbdnn"), run(scen, False, "lbdnn")
    assert fast["loop"] == "fmu-compiled"
    assert_figures(fast, slow, 0.0)
    assert fast["saturation_time"] == 0.0 and fast["saturation_time_per_input"] == [0.0] * 4
    assert_figures(fast, numpy_figures(fast, ts, scen.run.step, 0.0, 0.4), 1e-12)
