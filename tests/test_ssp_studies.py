"""init-search and sweep take an SSP system plant (``[plant] kind = "ssp"``) like an FMU plant.

Under Gauss–Seidel the system actuator -> four_state equals the single FMU with ``input_scale = K``
bit for bit (tests/test_ssp_system.py), so a search's every J and a sweep's every row are those of
the single FMU; the search's candidates go one at a time (an SSP system has no blocks).
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from cosim.studies.fmu_blocks import batch_unfit
from cosim.studies.init_search import search
from cosim.studies.sweep import Options, sweep
from lbkan_fmu.errors import ConfigError
from plants.ssp.system import SSPPlant
from tests.ssp_text import CTRL, ssp_scenario, system_folder
from tests.test_ssp_system import single_fmu


def test_init_search_scores_a_system_as_the_single_fmu(fmu_dir, tmp_path):
    scen = sc.load(ssp_scenario(tmp_path / "s.toml", system_folder(tmp_path, fmu_dir), 1.0))
    got = search(scen, "lbkan", candidates=3, horizon=0.2, workers=1)
    ref = search(single_fmu(tmp_path, fmu_dir["four_state_fmi2"], 1.0), "lbkan", candidates=3, horizon=0.2,
                 workers=1)
    assert np.all(np.isfinite(got.costs)) and got.costs.shape == (3,)
    assert np.array_equal(got.costs, ref.costs) and got.index == ref.index
    assert np.array_equal(got.theta0, ref.theta0)


def test_init_search_on_a_system_without_drift_is_refused(fmu_dir, tmp_path):
    ctrl = {k: v for k, v in CTRL.items() if k != "drift"}
    scen = sc.load(ssp_scenario(tmp_path / "s.toml", system_folder(tmp_path, fmu_dir), 1.0, ctrl=ctrl))
    with pytest.raises(ConfigError, match=r"init-search on SSP system .*SystemStructure\.ssd: needs \[plant\] drift"):
        search(scen, "lbkan", candidates=2, horizon=0.1, workers=1)


def test_a_system_is_searched_one_candidate_at_a_time(fmu_dir, tmp_path):
    with SSPPlant(system_folder(tmp_path, fmu_dir), CTRL["inputs"], CTRL["states"], CTRL["drift"]) as plant:
        assert batch_unfit(plant, None) == "an SSP system (the blocks' lanes are instances of one FMU)"


def test_a_sweep_over_the_coupling_gives_the_single_runs(fmu_dir, tmp_path):
    base = sc.load(ssp_scenario(tmp_path / "s.toml", system_folder(tmp_path, fmu_dir), 0.5))
    res = sweep(base, {"plant.coupling": ["gauss-seidel", "jacobi"]}, "product", ["lbkan"], [0], tmp_path / "out",
                Options(workers=1))
    assert len(res.rows) == 2 and not res.failed
    for r in res.rows:
        ref = execute(base.replace(plant__coupling=r["plant.coupling"]), 0)[0]
        assert ref["loop"] == "fmu-compiled"
        for m in ("rms_e", "rms_f", "theta_norm_max"):
            assert r[m] == ref[m], (r["plant.coupling"], m)
    gs, jacobi = sorted(res.rows, key=lambda r: r["plant.coupling"] != "gauss-seidel")
    single = execute(single_fmu(tmp_path, fmu_dir["four_state_fmi2"], 0.5), 0)[0]
    assert gs["rms_e"] == single["rms_e"] and jacobi["rms_e"] != single["rms_e"]
