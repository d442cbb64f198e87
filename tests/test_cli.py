"""The ``lbkan-fmu`` command line: outputs, exit codes, one-line errors."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.cli import main


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_run_writes_summary_timeseries_and_resolved_scenario(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--seed", "2", "--duration", "3", "--decimate", "5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for word in ("rms_e", "rms_f", "|theta|", "steps/s"):
        assert word in printed
    summary = json.loads((out / "summary.json").read_text())
    for key in ("rms_e", "rms_f", "seed", "controller", "steps", "wall_s", "rms_e_ss", "theta_norm_final"):
        assert key in summary
    assert summary["seed"] == 2 and summary["controller"] == "lbkan" and summary["steps"] == 3000
    assert (summary["loop"], summary["loop_reason"]) == ("fused", "")     # the paper scenario's fast path ran
    data = np.load(out / "timeseries.npz")
    for key in ("t", "x", "xd", "u", "e", "f", "phi_hat"):
        assert key in data
    assert data["x"].shape == (600, 4) and np.allclose(np.diff(data["t"]), 0.005)
    assert np.allclose(data["e"], data["x"] - data["xd"])
    snaps = np.load(out / "snapshots.npz")
    assert np.allclose(snaps["t"], [0.0, 2.999])          # every 10 s: the first and the last step
    assert snaps["theta"].shape == (2, 576) and snaps["eta_min"].shape == (2, 14)
    x = data["x"]
    assert np.all(snaps["eta_min"][-1, :4] <= x.min(axis=0)) and np.all(snaps["eta_max"][-1, :4] >= x.max(axis=0))
    resolved = sc.load(out / "scenario.toml")
    assert resolved.run.duration == 3.0 and resolved.run.record_every == 5


def test_run_is_reproducible_from_scenario_and_seed(tmp_path):
    for name in ("a", "b"):
        assert main(["run", "--seed", "5", "--duration", "1", "--out", str(tmp_path / name)]) == 0
    a, b = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("a", "b"))
    assert a["rms_e"] == b["rms_e"] and a["x0"] == b["x0"] and a["reference"] == b["reference"]
    # ... and the resolved scenario reproduces it too.
    assert main(["run", str(tmp_path / "a" / "scenario.toml"), "--seed", "5", "--out", str(tmp_path / "c")]) == 0
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["rms_f"] == a["rms_f"]


@pytest.mark.parametrize("setup,args,fragment", [
    (None, ["run", "missing.toml"], "missing.toml: scenario file not found"),
    ("[run]\nstep = -1.0\n", ["run", "bad.toml"], "bad.toml: run.step: expected a number > 0"),
    ("[run]\ncolour = 1\n", ["run", "bad.toml"], "bad.toml: run.colour: unknown key"),
    ("[controller.lbkan]\nwidths = [4, 6, 5]\ngrid_ranges = [[-8, 8], [-2, 2]]\n", ["run", "bad.toml"],
     "first and last width must equal the plant's state dimension 4"),
    (None, ["run", "--duration", "-3"], "expected a positive number"),
    (None, ["run", "--seed", "x"], "expected an integer"),
    (None, ["fly"], "invalid choice"),
])
def test_bad_input_is_one_line_exit_2_no_traceback(tmp_path, setup, args, fragment):
    if setup is not None:
        (tmp_path / "bad.toml").write_text(setup)
    res = cli(*args, "--out", str(tmp_path / "o"), cwd=tmp_path) if args[0] == "run" else cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert fragment in res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) <= 2     # argparse adds its usage line


def test_unreadable_scenario(tmp_path):
    path = tmp_path / "locked.toml"
    path.write_text("[run]\n")
    path.chmod(0)
    # Asked before the run: root ignores file modes, and the readable file was a whole paper run
    # (100 s simulated, the loop compiled cold in CI: 180 s of the suite) before the skip.
    if os.access(path, os.R_OK):
        pytest.skip("running as root: the file is readable anyway")
    res = cli("run", str(path), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "cannot read" in res.stderr


def test_help_everywhere():
    for args in (["--help"], ["run", "--help"]):
        res = cli(*args)
        assert res.returncode == 0 and "usage:" in res.stdout


def test_failed_run_exits_1_and_keeps_results(tmp_path):
    # k_e h = 50: the sampled loop is unstable and the state overflows.
    (tmp_path / "wild.toml").write_text("[run]\nstep = 0.5\nduration = 500.0\n[controller]\nk_e = 100.0\n")
    res = cli("run", str(tmp_path / "wild.toml"), "--out", str(tmp_path / "o"))
    assert res.returncode == 1, res.stdout + res.stderr
    assert "FAILED" in res.stdout
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert (tmp_path / "o" / "timeseries.npz").exists()
