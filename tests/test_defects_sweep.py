"""Issue 29, sweep items: the seed axis (3), unused axes (4), malformed --set (5)."""

import subprocess
import sys

import pytest

from cosim.config import scenario as sc
from cosim.config.sweep import plan
from cosim.errors import ConfigError
from cosim.studies.sweep import Options, sweep

BASE = sc.Scenario().replace(run__duration=0.05, run__steady_from=0.02)


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *args], capture_output=True, text=True, **kw)


def one_error_line(res) -> str:
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("lbkan-fmu: warning:")]
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


# -- 3: a run.seed axis gives the seeds; with --runs > 1 it is refused ---------------------------------------

def test_a_seed_axis_gives_each_runs_seed(tmp_path):
    specs = plan(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0])
    assert [s.seed for s in specs] == [1, 2]
    res = sweep(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0], tmp_path / "s", Options(workers=1))
    assert [r["seed"] for r in res.rows] == [1, 2]
    assert res.rows[0]["rms_e"] != res.rows[1]["rms_e"]      # two draws, not one run labelled twice


def test_a_seed_axis_with_several_seeds_per_point_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="'run.seed' gives each run's seed; it cannot be combined with 2 seeds"):
        plan(BASE, {"run.seed": [1, 2]}, "product", ["lbkan"], [0, 1])
    line = one_error_line(cli("--duration", "0.05", "--set", "run.seed=1,2", "--runs", "2",
                              "--out", str(tmp_path / "o")))
    assert "run.seed" in line and "--runs 2" in line
    line = one_error_line(cli("--duration", "0.05", "--set", "run.seed=1,2", "--seed", "4",
                              "--out", str(tmp_path / "o")))
    assert "--seed and the sweep axis run.seed are alternatives" in line
    assert not (tmp_path / "o").exists()
