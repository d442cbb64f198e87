"""Issue 29, item 7: ``compare`` runs the controller FMU a scenario names; ``--resume`` cannot change the batch."""

import json

import pytest

from cosim.cli import main
from cosim.config import scenario as sc
from cosim.run.export_controller import export_controller

SHORT = ["--duration", "0.2", "--workers", "1"]


@pytest.fixture(scope="module")
def fmu_scenario(tmp_path_factory):
    """A scenario file whose ``[controller] kind = "fmu"`` names an exported Lb-KAN."""
    home = tmp_path_factory.mktemp("ctrl")
    export_controller(sc.Scenario(), home / "K.fmu", "lbkan", 0)
    path = home / "with_fmu.toml"
    path.write_text('[controller]\nkind = "fmu"\nfmu = "K.fmu"\n', encoding="utf-8")
    return path


def _runs(out):
    return [(r["controller"], r["seed"], r["status"]) for r in json.loads((out / "summary.json").read_text())["runs"]]


def test_compare_runs_the_controller_fmu_the_scenario_names(fmu_scenario, tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", str(fmu_scenario), "--runs", "2", *SHORT, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "x 1 controllers" in printed and "\nfmu " in printed
    assert _runs(out) == [("fmu", 0, "truncated"), ("fmu", 1, "truncated")]
    # the run is the exported controller's (it names itself by its model identifier)
    assert json.loads((out / "runs" / "fmu" / "seed0" / "summary.json").read_text())["controller"] == \
        "lbkan_controller"


def test_controllers_without_the_scenarios_fmu_say_it_is_not_run(fmu_scenario, tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", str(fmu_scenario), "--runs", "1", "--controllers", "lbkan,lqr", *SHORT,
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    fmu = fmu_scenario.parent / "K.fmu"
    assert (f'lbkan-fmu: warning: {fmu_scenario}: [controller] kind = "fmu" ({fmu}) is not run: --controllers '
            f"lbkan,lqr does not name it (add it: --controllers fmu,lbkan,lqr)") in err
    assert _runs(out) == [("lbkan", 0, "truncated"), ("lqr", 0, "truncated")]


def test_a_resume_that_changes_the_batch_is_refused(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", "--runs", "2", "--controllers", "lbkan,lqr", *SHORT, "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    capsys.readouterr()
    assert main(["compare", "--runs", "2", "--controllers", "lbkan", "--resume", *SHORT, "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"lbkan-fmu: error: {out}: the batch there ran --controllers lbkan,lqr; --resume continues only the same "
        f"batch (not lbkan): use --controllers lbkan,lqr, or --force to start over")
    assert main(["compare", "--runs", "3", "--controllers", "lbkan,lqr", "--resume", *SHORT, "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"lbkan-fmu: error: {out}: the batch there ran seeds 0..1; --resume continues only the same batch "
        f"(not seeds 0..2): use --seed 0 --runs 2, or --force to start over")
    assert (out / "summary.json").read_text() == before
    # the same batch resumes (nothing left to run)
    assert main(["compare", "--runs", "2", "--controllers", "lbkan,lqr", "--resume", *SHORT, "--out", str(out)]) == 0


def test_a_sweep_resume_that_changes_the_controllers_is_refused(tmp_path, capsys):
    """``sweep --resume`` is the same rule as compare's (compare is the sweep without axes)."""
    out = tmp_path / "s"
    axis = ["--set", "controller.lbkan.gamma=4.2,10"]
    assert main(["sweep", *axis, "--runs", "1", "--controllers", "lbkan,lqr", *SHORT, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["sweep", *axis, "--runs", "1", "--controllers", "lbkan", "--resume", *SHORT,
                 "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"lbkan-fmu: error: {out}: the batch there ran --controllers lbkan,lqr; --resume continues only the same "
        f"batch (not lbkan): use --controllers lbkan,lqr, or --force to start over")
    assert main(["sweep", *axis, "--runs", "1", "--controllers", "lbkan,lqr", "--resume", *SHORT,
                 "--out", str(out)]) == 0
