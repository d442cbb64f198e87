"""Failures keep their results, and the three defects of issue 9, each through the CLI.

Each defect test fails on d0b7940 (checked by running this file with
``PYTHONPATH`` at a worktree of that commit): (1) an FMU scenario without
``drift`` under Lb-KAN crashed with a traceback (``TypeError`` in the
observers); (2) a diverged run (finite state, ``rms_e = inf``) was reported
``truncated``, exit 0; (3) after an FMI ``Error`` only ``fmu.log`` was written.
The tests use only the CLI and the project's FMUs, so they run on both trees.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.scenario_text import paper_fmu


def fmu_run(fmu, drift, start="", duration=1.0, record_every=1):
    return paper_fmu(fmu, duration, record_every=record_every, drift=drift) + f"[plant.start_values]\n{start}\n"


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def cli(*args, tmp):
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600)


def summary_of(folder):
    return json.loads((folder / "summary.json").read_text())


def test_defect_1_an_fmu_without_drift_runs_under_lbkan(fmu_dir, tmp_path):
    path = write(tmp_path, fmu_run(fmu_dir["four_state_fmi2"], drift=False))
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "truncated" and s["rms_f"] is None and s["rms_e"] > 0
    assert "f" not in np.load(tmp_path / "o" / "timeseries.npz").files


# The LQR designed for b = -I on the built-in plant (b = +I): positive feedback, x ~ e^{10 t}.  The state
# stays finite past 40 s (|x| ~ 1e173) while Σ‖e‖² overflows: the old tree reported it truncated.
DIVERGING = """
[run]
duration = 40.0
step = 0.002
record_every = 50
{limit}
[controller]
kind = "lqr"
[controller.lqr]
a = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
b = [[-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, -1.0]]
"""


def test_defect_2_a_diverged_run_is_failed_naming_the_state_and_the_time(tmp_path):
    res = cli("run", str(write(tmp_path, DIVERGING.format(limit=""))), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and "FAILED" in res.stdout
    # |x| passes state_limit = 1e9 near t = ln(1e9)/10 ≈ 2 s: the message names the component and the time.
    assert "beyond state_limit 1e+09" in s["message"] and s["message"].startswith("state x")
    assert 1.0 < s["t_end"] < 4.0 and f"t={s['t_end']:g}" in s["message"]
    ts = np.load(tmp_path / "o" / "timeseries.npz")
    assert ts["t"][-1] <= s["t_last_good"] < s["t_end"] and np.all(np.abs(ts["x"]) <= 1e9)


def test_a_metric_sum_overflow_fails_the_run_even_with_a_finite_state(tmp_path):
    res = cli("run", str(write(tmp_path, DIVERGING.format(limit="state_limit = 1e300"))), "--out",
              str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and "metric sum of rms_e" in s["message"], s["message"]


def faulty(tmp_path, fmu_dir, mode):
    # With drift (defect 1 aside): on d0b7940 these fail for want of summary.json alone.
    return write(tmp_path, fmu_run(fmu_dir["faulty_fmi2"], drift=True,
                                          start=f"fault_mode = {mode}\nfault_time = 0.5"))


@pytest.mark.parametrize("mode,call", [(2, "Error"), (3, "Fatal")])
def test_defect_3_an_fmi_error_keeps_the_summary_and_the_samples(fmu_dir, tmp_path, mode, call):
    res = cli("run", str(faulty(tmp_path, fmu_dir, mode)), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and f"fmi2DoStep returned {call} at t=0.5" in s["message"]
    assert s["t_end"] == pytest.approx(0.5) and s["t_last_good"] == pytest.approx(0.499)
    ts = np.load(tmp_path / "o" / "timeseries.npz")
    assert ts["t"].size == 500 and ts["t"][-1] == pytest.approx(0.499) and np.all(np.isfinite(ts["x"]))
    assert (tmp_path / "o" / "fmu.log").is_file()


def test_a_nan_state_from_the_fmu_names_the_variable(fmu_dir, tmp_path):
    res = cli("run", str(faulty(tmp_path, fmu_dir, 4)), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and s["message"] == "non-finite state x1 = nan at t=0.501"
    assert np.all(np.isfinite(np.load(tmp_path / "o" / "timeseries.npz")["x"]))


def test_a_crashed_child_leaves_a_summary_with_the_time_reached(fmu_dir, tmp_path):
    res = cli("run", str(faulty(tmp_path, fmu_dir, 5)), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1 and "SIGABRT" in res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and "crashed (SIGABRT)" in s["message"] and s["t_end"] == pytest.approx(0.5)


def test_a_crashed_child_keeps_every_chunk_it_had_written(fmu_dir, tmp_path):
    # The fault after more than one chunk of 2^16 steps: the first chunk was on disk when the
    # FMU aborted its process; the parent assembles it (issue 9: "every complete chunk").
    path = write(tmp_path, fmu_run(fmu_dir["faulty_fmi2"], drift=True, start="fault_mode = 5\nfault_time = 70.0",
                                   duration=80.0, record_every=10))
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 1 and "SIGABRT" in res.stderr and "samples up to t = " in res.stderr
    s = summary_of(tmp_path / "o")
    assert s["status"] == "failed" and s["t_end"] == pytest.approx(70.0)
    ts = np.load(tmp_path / "o" / "timeseries.npz")
    assert s["samples_kept"] == ts["t"].size >= (1 << 16) // 10
    assert np.all(np.diff(ts["t"]) > 0) and ts["t"][-1] == pytest.approx(s["t_last_good"]) and ts["t"][-1] < 70.0
    assert np.all(np.isfinite(ts["x"])) and ts["x"].shape == (ts["t"].size, 4)
    snaps = np.load(tmp_path / "o" / "snapshots.npz")
    assert snaps["theta"].shape[1] == 576 and not (tmp_path / "o" / ".parts").exists()


def test_a_crashed_run_in_a_compare_keeps_its_chunks_too(fmu_dir, tmp_path):
    path = write(tmp_path, fmu_run(fmu_dir["faulty_fmi2"], drift=True, start="fault_mode = 5\nfault_time = 70.0",
                                   duration=80.0, record_every=10))
    res = cli("compare", str(path), "--runs", "1", "--controllers", "lbkan", "--workers", "1",
              "--out", str(tmp_path / "c"), tmp=tmp_path)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    folder = tmp_path / "c" / "runs" / "lbkan" / "seed0"
    s = summary_of(folder)
    assert s["status"] == "failed" and "SIGABRT" in s["message"]
    ts = np.load(folder / "timeseries.npz")
    assert s["samples_kept"] == ts["t"].size >= (1 << 16) // 10 and ts["t"][-1] < 70.0
    assert not list((tmp_path / "c" / "runs" / "lbkan").glob(".*.tmp"))
