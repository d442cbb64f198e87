"""`plot` of an SSP system's run draws its signals per component (cosim/analysis/ssp_plots.py)."""

from __future__ import annotations

import tomllib

from cosim.analysis.ssp_plots import SYSTEM, component_signals, split_name
from tests.ssp_text import ssp_scenario, system_folder
from tests.test_fmu_runs import cli

PNG = b"\x89PNG\r\n\x1a\n"


def test_names_split_at_the_first_dot_and_connectors_belong_to_the_system():
    assert split_name("plant.inertia1.phi") == ("plant", "inertia1.phi")
    assert split_name("cmd1") == (SYSTEM, "cmd1")
    plant = {"inputs": ["actuator.u1", "cmd2"], "states": ["plant.x1"], "drift": ["plant.f1"],
             "observe": ["actuator.tau1"]}
    assert component_signals(plant) == {
        "actuator": [("inputs", "u", 0, "u1"), ("observe", "observe.actuator.tau1", -1, "tau1")],
        SYSTEM: [("inputs", "u", 1, "cmd2")],
        "plant": [("states", "x", 0, "x1"), ("drift", "f", 0, "f1")]}


def test_plot_writes_one_figure_per_component_named_by_it(fmu_dir, tmp_path):
    ssd = system_folder(tmp_path, fmu_dir)
    obs = ", ".join(f'"actuator.tau{i}"' for i in range(1, 5))
    scen = ssp_scenario(tmp_path / "s.toml", ssd, 0.5, f"observe = [{obs}]\n")
    run = cli("run", str(scen), "--out", str(tmp_path / "r"), tmp=tmp_path)
    assert run.returncode == 0, run.stderr
    assert tomllib.loads((tmp_path / "r" / "scenario.toml").read_text())["plant"]["kind"] == "ssp"
    res = cli("plot", str(tmp_path / "r"), "--out", str(tmp_path / "p"), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    pngs = sorted(p.name for p in (tmp_path / "p").glob("component_*.png"))
    assert pngs == ["component_actuator.png", "component_plant.png"]
    for name in pngs:
        assert (tmp_path / "p" / name).read_bytes()[:8] == PNG


def test_a_single_fmu_run_has_no_component_figures(fmu_dir, tmp_path):
    from tests.scenario_text import paper_fmu

    path = tmp_path / "s.toml"
    path.write_text(paper_fmu(fmu_dir["four_state_fmi2"], 0.5) + "[plant.start_values]\n")
    assert cli("run", str(path), "--out", str(tmp_path / "r"), tmp=tmp_path).returncode == 0
    res = cli("plot", str(tmp_path / "r"), "--out", str(tmp_path / "p"), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "p" / "states.png").is_file() and not list((tmp_path / "p").glob("component_*"))
