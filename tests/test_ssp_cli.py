"""``lbkan-fmu fmu build`` writes the split plant's SSD, ``fmu info`` lists a system, and the scenario of the
docs page runs (scenarios/ssp_actuator.toml)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, cwd):
    env = {**os.environ, "TMPDIR": str(cwd), "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


def test_build_writes_the_ssd_info_lists_it_and_the_scenario_runs(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios", ignore=shutil.ignore_patterns("reference-fmus"))
    res = cli("fmu", "build", "--out", "fmus-build", "actuator_fmi2", "four_state_fmi2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "actuator_four_state.ssd" in res.stdout and (tmp_path / "fmus-build" / "actuator_four_state.ssd").is_file()
    info = cli("fmu", "info", "fmus-build/actuator_four_state.ssd", cwd=tmp_path)
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert any(line.split()[:2] == ["actuator", "actuator_fmi2.fmu"] for line in lines)
    assert sum("actuator.tau" in line and "-> plant.u" in line for line in lines) == 4
    assert lines[-1].strip() == "Gauss-Seidel order: actuator -> plant"
    scen = tmp_path / "scenarios" / "ssp_actuator.toml"
    scen.write_text(scen.read_text().replace("duration = 20.0", "duration = 1.0"))
    run = cli("run", "scenarios/ssp_actuator.toml", "--out", "r", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == "truncated" and np.isfinite(summary["rms_e"]) and np.isfinite(summary["rms_f"])
    # Without [plant] drift the system tells no f: the run goes on, rms_f is not a number.
    scen.write_text("\n".join(line for line in scen.read_text().splitlines() if not line.startswith("drift")))
    run = cli("run", "scenarios/ssp_actuator.toml", "--out", "r2", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "r2" / "summary.json").read_text())
    assert np.isfinite(summary["rms_e"]) and summary["rms_f"] is None, summary["rms_f"]     # JSON's NaN: null


def test_info_on_a_bad_system_is_one_line(tmp_path):
    (tmp_path / "s.ssd").write_text("<nope/>")
    res = cli("fmu", "info", "s.ssd", cwd=tmp_path)
    assert res.returncode == 2 and "root element is 'nope', expected SystemStructureDescription" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_the_scenario_before_fmu_build_says_the_command(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios", ignore=shutil.ignore_patterns("reference-fmus"))
    res = cli("run", "scenarios/ssp_actuator.toml", "--out", "r", cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "plant.ssd: SSP file" in res.stderr and "lbkan-fmu fmu build --out" in res.stderr
    assert not (tmp_path / "r").exists()
