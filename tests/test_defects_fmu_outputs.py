"""Issue 29 items 19-21: what a plant's observed outputs and its integer inputs record.

19: a non-finite observed output fails the run, naming it, unless ``[plant] observe_nonfinite = "allow"``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FMU_DIR = Path(os.environ.get("LBKAN_FMU_DIR") or ROOT.parent / "shared" / "fmus" / "reference-fmus")
pytestmark = pytest.mark.skipif(not (FMU_DIR / "fmi3").is_dir(), reason=f"Reference FMUs not found at {FMU_DIR} "
                                                                        "(set LBKAN_FMU_DIR)")


def cli_run(tmp_path: Path, plant: str, name: str = "s", duration: float = 1.0, step: float = 0.1):
    """``lbkan-fmu run`` of an observe-only scenario with the ``[plant]`` lines ``plant``; ``(result, out)``."""
    scen = tmp_path / f"{name}.toml"
    scen.write_text(f"[run]\nduration = {duration}\nstep = {step}\nrecord_every = 1\nsteady_from = 0.5\n\n[plant]\nkind = \"fmu\"\n"
                    f"interface = \"cs\"\nx0 = \"fmu\"\n{plant}\n\n[controller]\nkind = \"none\"\n")
    out = tmp_path / f"out-{name}"
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scen), "--fmu-dir", str(FMU_DIR),
                          "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env={k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"})
    return res, out


FEEDTHROUGH_NAN = ('fmu = "fmi3/Feedthrough.fmu"\nobserve = ["Float64_continuous_output"]\n{extra}\n'
                   '[plant.start_values]\nFloat64_continuous_input = nan\n')


def test_nonfinite_observed_output_fails_the_run(tmp_path):
    res, out = cli_run(tmp_path, FEEDTHROUGH_NAN.format(extra=""))
    assert res.returncode == 1, (res.returncode, res.stdout, res.stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert summary["message"].startswith("non-finite observed output Float64_continuous_output = nan at t=0"), summary
    assert "observe_nonfinite" in summary["message"]
    assert "FAILED" in res.stdout and "Float64_continuous_output" in res.stdout


def test_nonfinite_observed_output_allowed_is_recorded(tmp_path):
    res, out = cli_run(tmp_path, FEEDTHROUGH_NAN.format(extra='observe_nonfinite = "allow"'))
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "truncated" and summary["steps"] == 10
    with np.load(out / "timeseries.npz") as z:
        series = z["observe.Float64_continuous_output"]
    assert series.shape == (10,) and np.isnan(series).all()


def test_observe_nonfinite_is_checked(tmp_path):
    res, _ = cli_run(tmp_path, 'fmu = "fmi3/Feedthrough.fmu"\nobserve_nonfinite = "ignore"')
    assert res.returncode == 2
    line = res.stderr.strip()
    assert "\n" not in line and "observe_nonfinite" in line and "expected \"fail\" or \"allow\"" in line, line
