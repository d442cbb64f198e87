"""The Reference FMU StateSpace (FMI 3.0) in closed loop under Lb-KAN, through ``input_matrix = B``.

Checked against an independent numpy model of the same linear system,
``x' = A x + B u``, driven by the recorded ``u`` held over each step, in the
FMU's own scheme (its co-simulation is forward Euler at FIXED_SOLVER_STEP =
1e-3, see tests/test_reference_fmus.py): equal to rounding.  The FMU comes
from ``$LBKAN_FMU_DIR`` or ``../shared/fmus/reference-fmus``; skipped, naming both, without it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi3/StateSpace.fmu")
FMU_DIR = REFERENCE.folder
SCENARIO = ROOT / "scenarios" / "reference-fmus" / "statespace_fmi3_lbkan.toml"
pytestmark = REFERENCE.skipif()


def euler(A, B, x0, us, h, h_fmu=1e-3):
    """The FMU's scheme: per communication step ``h`` with ``u`` held, ``h / h_fmu`` Euler steps."""
    x, xs = np.array(x0, dtype=float), []
    for u in us:
        xs.append(x.copy())
        for _ in range(round(h / h_fmu)):
            dx = np.array([sum(A[i, j] * x[j] for j in range(3)) for i in range(3)])
            dx = np.array([dx[i] + sum(B[i, j] * u[j] for j in range(3)) for i in range(3)])
            x = x + h_fmu * dx
    return np.array(xs)


def test_statespace_under_lbkan_with_input_matrix_matches_numpy_and_tracks(tmp_path):
    env = {**os.environ, "LBKAN_FMU_DIR": str(FMU_DIR), "TMPDIR": str(tmp_path)}
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(SCENARIO), "--out", str(out)],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads((out / "summary.json").read_text())
    ts = np.load(out / "timeseries.npz")
    from cosim.config import scenario as sc

    scen = sc.load(SCENARIO, fmu_dir=FMU_DIR)
    A, B = np.array(scen.plant.start_values["A"]), np.array(scen.plant.start_values["B"])
    assert np.array_equal(B, np.array(scen.plant.input_matrix)) and not np.allclose(A, np.diag(np.diag(A)))
    x, u, v = ts["x"], ts["u"], ts["v"]
    assert summary["status"] == "truncated" and x.shape == (scen.run.n_steps, 3)
    # The law's v applied as u = B⁻¹ v.
    assert np.abs(B @ u.T - v.T).max() <= 1e-12 * (1 + np.abs(v).max())
    # The closed loop is the linear system driven by the recorded u, in the FMU's scheme, to rounding.
    want = euler(A, B, np.zeros(3), u, scen.run.step)
    assert np.abs(x - want).max() <= 1e-12 * (1 + np.abs(want).max())
    # And it tracks: x' = A x + v, with A x the drift the KAN learns.
    assert summary["rms_e_ss"] < 0.1 < summary["rms_e"] and summary["rms_f"] is None


def run_cli(name: str, out: Path, tmp_path: Path):
    env = {**os.environ, "LBKAN_FMU_DIR": str(FMU_DIR), "TMPDIR": str(tmp_path)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(SCENARIO.parent / f"{name}.toml"), "--out",
                           str(out)], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


def test_observed_outputs_and_event_times_reach_the_run_folder(tmp_path):
    # Stair: no states, no inputs; its Integer counter recorded as int64 (u has the plant's 0 inputs).
    res = run_cli("stair_fmi3", tmp_path / "stair", tmp_path)
    assert res.returncode == 0, res.stderr
    ts = np.load(tmp_path / "stair" / "timeseries.npz")
    counter = ts["observe.counter"]
    assert counter.dtype == np.int64 and counter.size == ts["t"].size and ts["u"].shape == (ts["t"].size, 0)
    assert np.array_equal(counter, np.floor(ts["t"] + 1e-9).astype(np.int64) + 1)      # steps every second
    # BouncingBall (model exchange): the located bounces in the summary, h and v in the series.
    res = run_cli("bouncingball_fmi3_me", tmp_path / "ball", tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "ball" / "summary.json").read_text())
    ts = np.load(tmp_path / "ball" / "timeseries.npz")
    assert len(summary["event_times"]) >= 5 and all(np.diff(summary["event_times"]) > 0)
    assert {"observe.h", "observe.v"} <= set(ts.files) and ts["observe.h"].min() >= -1e-6
