"""Issue 29, item 1: ``compare`` and ``sweep`` on an FMU plant with a relative (or the default) ``--out``.

The workers' temporary folder (where each run unpacks its FMU) was made under
the relative ``--out``, and an FMU's resources are handed to it as a file URI,
which a relative path cannot be: every run failed.  The README's own command,
from a folder that is not the repository.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _cli(cwd, *args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd)


def _fresh_copy(tmp_path, built) -> Path:
    """A folder laid out as the README assumes: ``scenarios/rigid_body.toml`` and ``fmus-build/`` beside it."""
    home = tmp_path / "clone"
    (home / "scenarios").mkdir(parents=True)
    (home / "fmus-build").mkdir()
    shutil.copy(REPO / "scenarios" / "rigid_body.toml", home / "scenarios")
    shutil.copy(built["rigid_body_fmi2"], home / "fmus-build")
    return home


def test_compare_on_an_fmu_plant_with_the_default_relative_out(tmp_path, built):
    home = _fresh_copy(tmp_path, built)
    res = _cli(home, "compare", "scenarios/rigid_body.toml", "--runs", "2", "--controllers", "lbkan,lqr",
               "--duration", "0.5", "--workers", "2")
    assert "file URI" not in res.stdout + res.stderr
    assert res.returncode == 0, res.stdout + res.stderr
    (out,) = (home / "results").glob("compare-*")
    runs = json.loads((out / "summary.json").read_text())["runs"]
    assert [(r["controller"], r["status"]) for r in runs] == [("lbkan", "truncated"), ("lbkan", "truncated"),
                                                              ("lqr", "truncated"), ("lqr", "truncated")]
    assert (out / "runs" / "lqr" / "seed1" / "timeseries.npz").is_file()
    assert not (out / ".tmp").exists()          # the workers' temporary folders are gone


def test_sweep_on_an_fmu_plant_with_a_relative_out(tmp_path, built):
    home = _fresh_copy(tmp_path, built)
    res = _cli(home, "sweep", "scenarios/rigid_body.toml", "--set", "controller.lbkan.gamma=1,2",
               "--duration", "0.5", "--workers", "2", "--out", "rel/sweep")
    assert "file URI" not in res.stdout + res.stderr
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 runs (2 done, 0 failed)" in res.stdout
    lines = (home / "rel" / "sweep" / "runs.jsonl").read_text().splitlines()
    assert [json.loads(line)["status"] for line in lines] == ["truncated", "truncated"]
