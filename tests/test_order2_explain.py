"""Issue 27 item 5: ``lbkan-fmu explain`` and the decomposition of a second-order run name ζ's inputs.

ζ = [q; q̇] (or [q; q̇; qd; q̇d; q̈d]) is labelled by the plant's positions and velocities — the arm's
joints, an FMU's ``positions`` / ``velocities``, the linear plant's q_i — not ``x1 …``; a first-order
run keeps the paper's ``x_i``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import pytest

from cosim import cli
from cosim.analysis.decomposition_figure import node_name
from cosim.analysis.explain import explain_folder, format_explanation, markdown
from cosim.analysis.zeta_names import input_names, zeta_names
from lbkan_fmu.networks.kan import KAN

matplotlib.use("Agg")
ARM = Path(__file__).resolve().parents[1] / "scenarios" / "arm.toml"


def test_zeta_names_of_each_second_order_plant():
    assert zeta_names({"kind": "arm"}, {}) == ["q1", "q2", "q̇1", "q̇2"]
    fmu = {"kind": "fmu", "order": 2, "positions": ["mass.s"], "velocities": ["mass.v"]}
    assert zeta_names(fmu, {"network_input": "state"}) == ["mass.s", "mass.v"]
    assert zeta_names(fmu, {"network_input": "state+reference"}) == ["mass.s", "mass.v", "qd1", "q̇d1", "q̈d1"]
    lin = {"kind": "linear", "order": 2, "a": [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]}
    assert zeta_names(lin, {}) == ["q1", "q2", "q̇1", "q̇2"]
    assert zeta_names({"kind": "four_state"}, {}) is None
    assert zeta_names({"kind": "fmu", "states": ["x"]}, {}) is None


def test_a_folder_without_a_readable_scenario_or_of_order_1_keeps_x_i(tmp_path):
    assert input_names(tmp_path, 3) == ["x1", "x2", "x3"]
    (tmp_path / "scenario.toml").write_text('[plant]\nkind = "four_state"\n', encoding="utf-8")
    assert input_names(tmp_path, 4) == ["x1", "x2", "x3", "x4"]
    (tmp_path / "scenario.toml").write_text('[plant]\nkind = "arm"\n', encoding="utf-8")
    assert input_names(tmp_path, 4) == ["q1", "q2", "q̇1", "q̇2"]
    assert input_names(tmp_path, 10) == [f"x{i + 1}" for i in range(10)]      # not this ζ: no names made up
    kan = KAN((4, 2, 2), 5, 3, ((-1.0, 1.0), (-1.0, 1.0)))
    assert node_name(kan, 0, 2, ["q1", "q2", "q̇1", "q̇2"]) == "q̇1" and node_name(kan, 0, 2) == "$x_{3}$"


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("arm")
    text = ARM.read_text(encoding="utf-8").replace("duration = 20.0", "duration = 0.3").replace(
        "steady_from = 5.0", "steady_from = 0.1").replace("snapshot_every = 5.0", "snapshot_every = 0.1")
    path = tmp / "arm.toml"
    path.write_text(text, encoding="utf-8")
    assert cli.main(["run", str(path), "--out", str(tmp / "out")]) == 0
    return tmp / "out"


def test_explain_of_an_arm_run_names_the_joints(arm_run):
    result = explain_folder(arm_run)
    assert result["inputs"] == ["q1", "q2", "q̇1", "q̇2"]
    line = "inputs (ζ): x1 = q1, x2 = q2, x3 = q̇1, x4 = q̇2"
    assert line in format_explanation(result).splitlines()
    assert f"- {line}" in markdown(result).splitlines()
