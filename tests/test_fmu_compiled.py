"""The compiled FMU loop (cosim/loop/fmu_fast.py) against the generic master on the project's FMUs.

The generic loop is the reference: the recorded rows, the θ̂ snapshots, the final θ̂ and the
outcomes are the same bit for bit (the same C calls, the same kernels, the same arithmetic).
The metrics agree to 1e-12 relative only: the Recorder's ‖e‖² and ‖f − Φ̂‖² are numpy dot
products (OpenBLAS here: a chain of fused multiply-adds), the compiled loop's are plain sums,
as in the fused loop of the built-in plant.
"""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.companions import companion_arrays
from cosim.run.runner import execute
from tests.scenario_text import paper_fmu
from tests.test_fmu_runs import cli

METRICS = ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss", "theta_norm_max")


def _scenario(tmp_path, fmu, interface="cs", duration=2.0, plant="", start="", tail="") -> sc.Scenario:
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu, duration, interface=interface, record_every=1) + plant
                    + f"[plant.start_values]\n{start}\n{tail}")
    return sc.load(path).replace(run__snapshot_every=0.25, run__steady_from=1.0)


def _both(scen, kind=None):
    """(compiled, generic): each (summary, arrays, snapshots, outcome, final θ̂)."""
    out = []
    for fast in (True, False):
        summary, rec, outcome, s = execute(scen, 0, fast=fast, kind=kind)
        out.append((summary, {**rec.arrays(), **companion_arrays(rec)}, rec.snapshots(), outcome,
                    s.controller.get_params()))
    return out


def assert_same(compiled, generic):
    (sa, aa, na, oa, ta), (sb, ab, nb, ob, tb) = compiled, generic
    assert (oa.steps, oa.t_end, oa.status, oa.message) == (ob.steps, ob.t_end, ob.status, ob.message)
    assert aa.keys() == ab.keys() and na.keys() == nb.keys()
    for key in aa:
        assert np.array_equal(aa[key], ab[key], equal_nan=True), key
    for key in na:
        assert np.array_equal(na[key], nb[key], equal_nan=True), key
    assert np.array_equal(ta, tb)
    for key in METRICS:
        assert sa[key] == pytest.approx(sb[key], rel=1e-12, nan_ok=True), key


@pytest.mark.parametrize("name,interface", [("four_state_fmi2", "cs"), ("four_state_fmi3", "cs"),
                                            ("four_state_fmi2", "me"), ("four_state_fmi3", "me")])
def test_the_compiled_loop_is_the_generic_loop(fmu_dir, tmp_path, name, interface):
    compiled, generic = _both(_scenario(tmp_path, fmu_dir[name], interface))
    assert compiled[0]["loop"] == "fmu-compiled" and compiled[0]["loop_reason"] == ""
    assert generic[0]["loop"] == "generic"
    assert compiled[3].status == "truncated"
    assert_same(compiled, generic)


@pytest.mark.parametrize("kind", ["lbdnn", "lblstm"])
def test_the_baselines_take_it_too(fmu_dir, tmp_path, kind):
    compiled, generic = _both(_scenario(tmp_path, fmu_dir["four_state_fmi3"]), kind)
    assert compiled[0]["loop"] == "fmu-compiled"
    assert_same(compiled, generic)


def test_maps_limits_and_the_state_map_inside_the_compiled_loop(fmu_dir, tmp_path):
    # x = 2 y + 0.5 measured, u = 0.5 v + 0.05 applied (the gain of the state map undone), clipped at ±6
    plant = ("state_scale = [2.0]\nstate_offset = [0.5]\ninput_scale = [0.5]\ninput_offset = [0.05]\n"
             "u_min = [-3.0]\nu_max = [3.0]\n")
    for interface in ("cs", "me"):
        compiled, generic = _both(_scenario(tmp_path, fmu_dir["four_state_fmi2"], interface, plant=plant))
        assert compiled[0]["loop"] == "fmu-compiled"
        assert compiled[0]["clipped_samples"] == generic[0]["clipped_samples"] > 0
        assert compiled[0]["clipped_per_input"] == generic[0]["clipped_per_input"]
        assert {"v", "clipped"} <= compiled[1].keys()
        assert_same(compiled, generic)


def test_a_full_input_matrix_and_rk4_substeps(fmu_dir, tmp_path):
    plant = ('input_matrix = [[1.0, 0.2, 0.0, 0.0], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], '
             '[0.1, 0.0, 0.0, 1.0]]\nu_max = [8.0]\nn_substeps = 3\n')
    compiled, generic = _both(_scenario(tmp_path, fmu_dir["four_state_fmi3"], "me", plant=plant))
    assert compiled[0]["loop"] == "fmu-compiled"
    assert_same(compiled, generic)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
@pytest.mark.parametrize("period,n_sub,inside", [(0.0125, 1, True), (0.004, 1, False), (0.0037, 2, True)])
def test_time_events_hand_the_step_to_the_plant_solver(fmu_dir, tmp_path, monkeypatch, name, period, n_sub,
                                                       inside):
    # A model-exchange FMU announcing time events (event_period; nothing changes at them): the kernel
    # hands each step with an event to the plant's Python solver, which cuts its solver step there
    # (inside: events fall inside solver steps; else on step ends, event mode only).
    from cosim.loop import fmu_fast

    handed = []
    complete = fmu_fast._complete_me_step
    monkeypatch.setattr(fmu_fast, "_complete_me_step", lambda *a: handed.append(a[5]) or complete(*a))
    scen = _scenario(tmp_path, fmu_dir[name], "me", duration=0.5, plant=f"n_substeps = {n_sub}\n",
                     start=f"event_period = {period}")
    compiled, generic = _both(scen)
    assert compiled[0]["loop"] == "fmu-compiled" and compiled[3].status == "truncated"
    assert len(handed) == pytest.approx(0.5 / period, abs=1)
    assert_same(compiled, generic)
    plain = execute(scen.replace(plant__start_values={"event_period": 0.0}), 0)[1].arrays()["x"]
    assert np.array_equal(plain, compiled[1]["x"]) != inside      # a cut solver step changes the numbers


def test_a_negative_event_period_is_refused(fmu_dir, tmp_path):
    from cosim.errors import RunError

    scen = _scenario(tmp_path, fmu_dir["four_state_fmi2"], "me", start="event_period = -1.0")
    with pytest.raises(RunError, match="event_period must be >= 0"):
        execute(scen, 0)


@pytest.mark.parametrize("mode,status,fragment", [
    (1, "terminated", "fmi2DoStep returned Discard at t=0.5"),
    (2, "failed", "fmi2DoStep returned Error at t=0.5"),
    (3, "failed", "fmi2DoStep returned Fatal at t=0.5"),
    (4, "failed", "non-finite state x1 = nan"),
])
def test_a_faulty_fmu_ends_the_same_way(fmu_dir, tmp_path, mode, status, fragment):
    scen = _scenario(tmp_path, fmu_dir["faulty_fmi2"], duration=1.0, start=f"fault_mode = {mode}\nfault_time = 0.5")
    compiled, generic = _both(scen)
    assert compiled[0]["loop"] == "fmu-compiled"
    assert compiled[3].status == status and fragment in compiled[3].message, compiled[3].message
    assert compiled[0]["t_end"] == generic[0]["t_end"] and compiled[0]["t_last_good"] == generic[0]["t_last_good"]
    assert_same(compiled, generic)


def test_the_cli_runs_an_fmu_in_the_compiled_loop(fmu_dir, tmp_path):
    # In the run's child process, with its progress observer (a crash is reported at the time reached).
    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu_dir["four_state_fmi2"], 1.0) + "[plant.start_values]\n")
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert (summary["loop"], summary["loop_reason"]) == ("fmu-compiled", "")
    crash = tmp_path / "c.toml"
    crash.write_text(paper_fmu(fmu_dir["faulty_fmi2"], 1.0) + "[plant.start_values]\nfault_mode = 5\n"
                     "fault_time = 0.5\n")
    res = cli("run", str(crash), "--out", str(tmp_path / "c"), tmp=tmp_path)
    assert res.returncode == 1 and "crashed (SIGABRT) at t = 0.5" in res.stdout + res.stderr


def test_observed_outputs_fall_back_to_the_generic_loop_and_say_why(fmu_dir, tmp_path, caplog):
    scen = _scenario(tmp_path, fmu_dir["four_state_fmi2"], plant='observe = ["f1"]\n')
    with caplog.at_level(logging.WARNING, logger="cosim.run.runner"):
        summary, _, outcome, _ = execute(scen, 0)
    assert outcome.status == "truncated"
    assert summary["loop"] == "generic" and "observed FMU outputs" in summary["loop_reason"]
    assert any("generic loop, not the compiled one" in r.getMessage() for r in caplog.records)


def test_an_expected_fallback_is_not_logged(fmu_dir, tmp_path, caplog):
    scen = _scenario(tmp_path, fmu_dir["four_state_fmi2"], tail='[controller]\nkind = "none"\n')
    with caplog.at_level(logging.WARNING, logger="cosim.run.runner"):
        summary, _, _, _ = execute(scen, 0)
    assert summary["loop"] == "generic" and "has no compiled step" in summary["loop_reason"]
    assert not caplog.records
