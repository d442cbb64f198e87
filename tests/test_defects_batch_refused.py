"""A batch refused for its scenario leaves its folder as it found it: no manifest, so the same command
after the fix (here: building the project's FMU) runs instead of "holds an earlier sweep or batch"."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _compare(cwd: Path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("LBKAN_FMU_DIR", None)
    return subprocess.run([sys.executable, "-m", "cosim.cli", "compare", "scenarios/rigid_body.toml", "--runs", "2",
                           "--duration", "0.5", "--controllers", "lbkan,lqr", "--out", "out"],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_a_batch_refused_for_a_missing_project_fmu_writes_no_manifest(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")       # no fmus-build/ beside it
    for attempt in range(2):
        res = _compare(tmp_path)
        assert res.returncode == 2, res.stderr
        line = res.stderr.strip().splitlines()[-1]
        assert "rigid_body_fmi2.fmu does not exist" in line and "lbkan-fmu fmu build" in line, (attempt, line)
        assert not (tmp_path / "out" / "manifest.json").exists()
        assert not (tmp_path / "out" / "runs.jsonl").exists()
