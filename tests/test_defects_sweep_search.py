"""Issue 29 item 26: init-search and reproduce on the built-in plant with actuator limits or an input map
honour them (each candidate is the closed loop a run with those limits makes), instead of an AttributeError."""

import subprocess
import sys

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from cosim.storage.init_files import save_init
from cosim.studies.init_search import search

HORIZON = 0.2
LIMITED = sc.from_dict({"run": {"duration": 0.2, "steady_from": 0.1},
                        "plant": {"u_min": [-2.0], "u_max": [2.0], "input_scale": [1.0, 2.0, 1.0, 1.0]}})


def test_the_search_honours_the_limits_and_its_cost_is_the_runs(tmp_path):
    res = search(LIMITED, "lbkan", candidates=3, horizon=HORIZON, search_seed=1000, workers=1)
    assert res.costs.shape == (3,) and np.isfinite(res.costs).all()
    # The best candidate's J is the rms_f of the run with the limits from it: J = rms_f² · horizon.
    path = tmp_path / "init.npz"
    save_init(path, res)
    scen = LIMITED.replace(controller__lbkan=sc.KANConfig(init=str(path)), run__duration=HORIZON)
    summary = execute(scen, 1000, kind="lbkan")[0]
    assert summary["clipped_samples"] > 0                    # the limits do cut
    assert res.cost == pytest.approx(summary["rms_f"] ** 2 * HORIZON, rel=1e-12)
    # Without the limits the same candidates score otherwise (the blocks' loop).
    free = search(LIMITED.replace(plant=sc.PlantConfig()), "lbkan", candidates=3, horizon=HORIZON, search_seed=1000)
    assert not np.allclose(free.costs, res.costs)
    # Worker processes give the same costs.
    two = search(LIMITED, "lbkan", candidates=3, horizon=HORIZON, search_seed=1000, workers=2)
    assert np.array_equal(two.costs, res.costs)


def test_init_search_and_reproduce_run_with_limits_from_the_cli(tmp_path):
    f = tmp_path / "limited.toml"
    f.write_text("[run]\nduration = 0.1\nsteady_from = 0.05\n[plant]\nu_min = [-2.0]\nu_max = [2.0]\n")
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "init-search", str(f), "--controller", "lbdnn",
                          "--candidates", "2", "--horizon", "0.1", "--workers", "1", "--out", str(tmp_path / "i.npz")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and "limits are applied to every candidate" in res.stderr
    assert (tmp_path / "i.npz").is_file() and "lbdnn init-search: 2 candidates" in res.stdout
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "reproduce", str(f), "--runs", "1", "--candidates", "2",
                          "--horizon", "0.05", "--workers", "1", "--out", str(tmp_path / "rep")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "rep" / "table1.csv").is_file() and "Traceback" not in res.stderr
