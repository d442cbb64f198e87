"""Issue 29 items 22-25: what a run that ends early keeps and says, the run printout, a missing FMU."""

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
SCEN = ROOT / "scenarios" / "reference-fmus"
needs_fmus = pytest.mark.skipif(not (FMU_DIR / "fmi3").is_dir(), reason=f"Reference FMUs not found at {FMU_DIR} "
                                                                         "(set LBKAN_FMU_DIR)")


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
