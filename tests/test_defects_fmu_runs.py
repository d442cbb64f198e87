"""Issue 29 items 22-25: what a run that ends early keeps and says, the run printout, a missing FMU."""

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
REFERENCE = reference_fmus("fmi2", "fmi3")
FMU_DIR = REFERENCE.folder or Path("/nonexistent")
SCEN = ROOT / "scenarios" / "reference-fmus"
needs_fmus = REFERENCE.skipif()


def cli(*args, cwd=ROOT, env_dir: bool = False):
    env = {k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"}
    if env_dir:
        env["LBKAN_FMU_DIR"] = str(FMU_DIR)
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300)


def with_step(tmp_path: Path, base: str, step: float) -> Path:
    text = (SCEN / f"{base}.toml").read_text().replace("step = 0.2", f"step = {step}")
    path = tmp_path / f"{base}.toml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------- 22: a terminated run keeps its last samples

@needs_fmus
@pytest.mark.parametrize("fmi", [2, 3])
def test_terminated_run_keeps_the_last_step_and_the_state_reached(tmp_path, fmi):
    out = tmp_path / "run"
    res = cli("run", str(with_step(tmp_path, f"stair_fmi{fmi}", 0.01)), "--fmu-dir", str(FMU_DIR), "--out", str(out))
    assert res.returncode == 0, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "terminated" and s["steps"] == 900 and s["t_end"] == pytest.approx(9.0)
    with np.load(out / "timeseries.npz") as z:
        t, counter = z["t"], z["observe.counter"]
    assert t.size == 901
    assert t[-2] == pytest.approx(8.99) and t[-1] == pytest.approx(9.0)
    assert counter[-2] == 9 and counter[-1] == 10        # the FMU's state at 9 s, where it stopped
    assert s["t_last_good"] == pytest.approx(9.0)


# ---------------------------------------------------------------- 23: a failed run's final θ̂

FAILING = ("[run]\nduration = 20.0\nstate_limit = 1.0\nsnapshot_every = 1.0\nrecord_every = 1\n"
           "[plant]\nx0 = [0.1, 0.1, 0.1, 0.1]\n{plant}")


def _check_final(summary, series_t, series_tn, snaps):
    assert summary["status"] == "failed" and "beyond state_limit 1" in summary["message"], summary
    assert 0 < summary["steps"] < 20000
    assert series_t[-1] == pytest.approx(summary["t_last_good"], abs=1e-12)
    assert snaps["t"][-1] == pytest.approx(summary["t_last_good"], abs=1e-12) and snaps["t"].size == 2
    final = float(np.linalg.norm(snaps["theta"][-1]))
    assert final > 1.0 and summary["theta_norm_final"] == pytest.approx(final, rel=1e-12)
    assert series_tn[-1] == pytest.approx(final, rel=1e-12)


@pytest.mark.parametrize("plant", ["", "u_min = [-100.0]\nu_max = [100.0]\n"], ids=["fused", "generic"])
def test_failed_run_keeps_its_final_theta(tmp_path, plant):
    path = tmp_path / "fail.toml"
    path.write_text(FAILING.format(plant=plant))
    out = tmp_path / "run"
    res = cli("run", str(path), "--out", str(out))
    assert res.returncode == 1, res.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["loop"] == ("fused" if not plant else "generic")
    with np.load(out / "timeseries.npz") as z, np.load(out / "snapshots.npz") as sn:
        _check_final(s, z["t"], z["theta_norm"], dict(sn))
        assert "eta_min" in sn.files and sn["eta_min"].shape[0] == 2


def test_failed_run_in_memory_keeps_its_final_theta(tmp_path):
    from cosim.config import scenario as sc
    from cosim.run.runner import execute

    path = tmp_path / "fail.toml"
    path.write_text(FAILING.format(plant=""))
    summary, rec, _, _ = execute(sc.load(path), 0)
    series = rec.arrays()
    _check_final(summary, series["t"], series["theta_norm"], rec.snapshots())


# ---------------------------------------------------------------- 24: small ones

@needs_fmus
def test_fmu_info_prints_a_number_as_a_number():
    res = cli("fmu", "info", str(FMU_DIR / "fmi3" / "StateSpace.fmu"))
    assert res.returncode == 0, res.stderr
    line = next(l for l in res.stdout.splitlines() if l.startswith("fixedInternalStepSize"))
    assert line.split()[1] == "1", line                     # the attribute's value, not True


@needs_fmus
def test_generic_loop_warning_reaches_the_terminal(tmp_path):
    text = (SCEN / "statespace_fmi3_lbkan.toml").read_text().replace('x0 = "fmu"', 'x0 = "fmu"\nobserve = ["x"]')
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "run"
    res = cli("run", str(path), "--fmu-dir", str(FMU_DIR), "--duration", "0.2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "generic loop, not the compiled one: observed FMU outputs" in res.stderr, res.stderr
    assert "generic loop" not in (out / "fmu.log").read_text()


def test_small_metrics_print_with_significant_digits(tmp_path):
    # one sample, x(0) 1e-5 off a zero reference: rms_e = 1e-5, which 4 decimals print as 0.0000
    path = tmp_path / "s.toml"
    path.write_text("[run]\nduration = 0.001\n[plant]\nx0 = [1e-5, 0.0, 0.0, 0.0]\n"
                    "[reference]\namplitude = [0.0, 0.0]\n")
    res = cli("run", str(path), "--out", str(tmp_path / "run"))
    assert res.returncode == 0, res.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["rms_e"] == pytest.approx(1e-5, rel=1e-9), s["rms_e"]
    line = next(l for l in res.stdout.splitlines() if l.strip().startswith("rms_e"))
    assert line.split()[1] == format(s["rms_e"], ".5g") and "e-0" in line.split()[1], line


def test_one_value_is_not_1_or_1_values(tmp_path):
    from cosim.config.plant import one_or

    assert one_or(1) == "1 value" and one_or(4) == "1 or 4 values"


@needs_fmus
def test_u_const_count_message_for_one_input(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(f'[run]\nduration = 0.1\n[plant]\nkind = "fmu"\nfmu = "{FMU_DIR / "fmi3" / "Feedthrough.fmu"}"\n'
                    'interface = "cs"\ninputs = ["Float64_continuous_input"]\n'
                    '[controller]\nkind = "none"\nu_const = [1.0, 2.0]\n')
    res = cli("run", str(path), "--out", str(tmp_path / "run"))
    assert res.returncode == 2, res.stderr
    assert "controller.u_const: expected 1 value (one per plant input" in res.stderr, res.stderr
    assert "1 or 1" not in res.stderr


@needs_fmus
def test_observe_only_run_prints_na_and_keeps_the_fmu_state(tmp_path):
    out = tmp_path / "run"
    res = cli("run", str(SCEN / "stair_fmi3.toml"), "--fmu-dir", str(FMU_DIR), "--out", str(out))
    assert res.returncode == 0, res.stderr
    lines = {l.split()[0]: l for l in res.stdout.splitlines()[1:] if l.strip()}
    assert lines["rms_e"].split()[1] == "n/a" and lines["|theta|"].split()[1] == "n/a", res.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["x0_source"] == "fmu"
    # Stair: one time for the one event, in the first line, the message and the summary
    first = res.stdout.splitlines()[0]
    assert "(t = 9 s)" in first and first.endswith("at t=9"), first
    assert s["t_end"] == 9.0 and s["t_last_good"] == 9.0 and s["message"].endswith("at t=9")


# ---------------------------------------------------------------- 25: a missing FMU

def _one_line(res) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    return lines[0]


def test_missing_reference_fmu_names_scenario_key_and_fmu_dir(tmp_path):
    scen = SCEN / "vanderpol_fmi3_cs.toml"
    line = _one_line(cli("run", str(scen), "--out", str(tmp_path / "o")))
    assert f"{scen}: plant.fmu: FMU file {SCEN / 'fmi3' / 'VanDerPol.fmu'} does not exist" in line, line
    assert "--fmu-dir" in line and "LBKAN_FMU_DIR" in line and "Reference FMUs" in line, line
    assert not (tmp_path / "o").exists()          # refused before any folder is made
    line = _one_line(cli("run", str(scen), "--fmu-dir", str(tmp_path), "--out", str(tmp_path / "o")))
    assert f"FMU file {tmp_path / 'fmi3' / 'VanDerPol.fmu'} does not exist" in line
    assert f"looked for in the FMU folder {tmp_path}, given by --fmu-dir or LBKAN_FMU_DIR" in line, line


def test_missing_fmu_of_a_user_scenario(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[plant]\nkind = "fmu"\nfmu = "VanDerPoll.fmu"\nx0 = "fmu"\n[controller]\nkind = "none"\n')
    line = _one_line(cli("run", str(path), "--out", str(tmp_path / "o")))
    assert line.startswith(f"lbkan-fmu: error: {path}: plant.fmu: FMU file {tmp_path / 'VanDerPoll.fmu'} does "
                           "not exist (looked for in the scenario's folder; another folder: --fmu-dir"), line


def test_missing_project_fmu_names_scenario_key_and_build_command(tmp_path):
    path = tmp_path / "rb.toml"
    path.write_text('[plant]\nkind = "fmu"\nfmu = "rigid_body_fmi2.fmu"\nx0 = "fmu"\n[controller]\nkind = "none"\n')
    line = _one_line(cli("run", str(path), "--out", str(tmp_path / "o")))
    assert line.startswith(f"lbkan-fmu: error: {path}: plant.fmu: FMU file {tmp_path / 'rigid_body_fmi2.fmu'} "
                           "does not exist"), line
    assert line.endswith(f"build it with `lbkan-fmu fmu build --out {tmp_path} rigid_body_fmi2`"), line
