"""FMU plants end to end through ``lbkan-fmu run`` and ``compare``: results, faults, bad input."""

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.studies.compare import compare
from cosim.studies.sweep import Options, sweep
from cosim.run.runner import execute
from tests.scenario_text import paper_fmu



def scenario_file(tmp_path, fmu, interface="cs", duration=10.0, extra="", name="s.toml"):
    path = tmp_path / name
    path.write_text(paper_fmu(fmu, duration, interface=interface) + f"[plant.start_values]\n{extra}\n")
    return path


def cli(*args, tmp):
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env)


@pytest.mark.parametrize("name,interface", [("four_state_fmi2", "cs"), ("four_state_fmi3", "cs"),
                                            ("four_state_fmi2", "me"), ("four_state_fmi3", "me")])
def test_fmu_run_matches_the_builtin_plant(fmu_dir, tmp_path, name, interface):
    scen = sc.load(scenario_file(tmp_path, fmu_dir[name], interface))
    fmu, rec_f, out_f, _ = execute(scen, 0)
    builtin, rec_b, out_b, _ = execute(sc.Scenario().replace(run__duration=10.0), 0)
    assert out_f.status == out_b.status == "truncated"
    assert (fmu["loop"], builtin["loop"]) == ("fmu-compiled", "fused")
    assert np.abs(rec_f.arrays()["x"] - rec_b.arrays()["x"]).max() <= 1e-9
    assert fmu["rms_f"] == pytest.approx(builtin["rms_f"], rel=1e-9)


def test_run_with_an_fmu_writes_the_same_files(fmu_dir, tmp_path):
    path = scenario_file(tmp_path, fmu_dir["four_state_fmi2"], duration=2.0)
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    names = {p.name for p in (tmp_path / "o").iterdir()}
    assert {"summary.json", "timeseries.npz", "snapshots.npz", "scenario.toml"} <= names
    assert "f" in np.load(tmp_path / "o" / "timeseries.npz")
    assert sc.load(tmp_path / "o" / "scenario.toml").plant.fmu == str(fmu_dir["four_state_fmi2"])


def leftovers(tmp_path):
    return [p for p in tmp_path.iterdir() if p.name.startswith(("tmp", "lbkan-fmu-run-"))]


@pytest.mark.parametrize("mode,code,fragment", [
    (1, 0, "ended by the plant"),
    (2, 1, "fmi2DoStep"),
    (3, 1, "Fatal"),
    (4, 1, "non-finite"),
    (5, 1, "crashed (SIGABRT) at t = 0.5"),
])
def test_each_fault_mode_ends_cleanly(fmu_dir, tmp_path, mode, code, fragment):
    path = scenario_file(tmp_path, fmu_dir["faulty_fmi2"], duration=1.0,
                         extra=f"fault_mode = {mode}\nfault_time = 0.5")
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == code, res.stdout + res.stderr
    assert fragment in res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    assert not leftovers(tmp_path)
    if mode == 1:
        summary = json.loads((tmp_path / "o" / "summary.json").read_text())
        assert summary["status"] == "terminated" and summary["t_end"] == pytest.approx(0.5)
        # the state at the stop (the sample of the step the FMU refused) is kept (issue 29 item 22)
        assert np.load(tmp_path / "o" / "timeseries.npz")["t"][-1] == pytest.approx(0.5)
        assert summary["t_last_good"] == pytest.approx(0.5)


def test_a_crashing_run_in_a_batch_fails_alone(fmu_dir, tmp_path):
    # The fault mode as a sweep axis: the runs that abort their process fail, the others complete.
    base = sc.load(scenario_file(tmp_path, fmu_dir["faulty_fmi2"], duration=1.0, extra="fault_time = 0.5"))
    res = sweep(base, {"plant.start_values.fault_mode": [0, 5]}, "product", ["lbkan"], [0, 1], tmp_path / "b",
                Options(workers=2))
    by = {(r["plant.start_values.fault_mode"], r["seed"]): r for r in res.rows}
    assert [by[(0, s)]["status"] for s in (0, 1)] == ["truncated", "truncated"]
    for s in (0, 1):
        bad = by[(5, s)]
        assert bad["status"] == "failed" and "SIGABRT" in bad["message"] and "t = 0.5" in bad["message"]
        assert json.loads((tmp_path / "b" / "runs" / bad["id"] / "summary.json").read_text())["status"] == "failed"


def test_compare_on_an_fmu_for_lbkan_and_lqr(fmu_dir, tmp_path):
    scen = sc.load(scenario_file(tmp_path, fmu_dir["four_state_fmi2"], duration=5.0)).replace(run__steady_from=2.0)
    res = compare(scen, ["lbkan", "lqr"], 2, 0, 2, tmp_path / "cmp")
    assert [r["completed"] for r in res.table] == [2, 2]
    ss = {r["controller"]: r["rms_e_ss_mean"] for r in res.table}
    assert ss["lbkan"] < ss["lqr"]


def without_state_support(src, dst):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"')
            zout.writestr(item, data)


def test_lqr_on_an_fmu_without_state_support_says_what_to_add(fmu_dir, tmp_path):
    fmu = tmp_path / "nostate.fmu"
    without_state_support(fmu_dir["four_state_fmi2"], fmu)
    path = scenario_file(tmp_path, fmu, duration=1.0)
    res = cli("compare", str(path), "--runs", "1", "--controllers", "lbkan,lqr", "--out", str(tmp_path / "o"),
              tmp=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "canGetAndSetFMUstate" in res.stderr and "[controller.lqr] A" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("edit,fragment", [
    (lambda t, f: t.replace(str(f), str(f) + ".missing"), "does not exist"),
    (lambda t, f: t.replace('"x4"]', '"xx4"]'), "did you mean 'x4'"),
    (lambda t, f: t.replace('interface = "cs"', 'interface = "me"').replace("four_state_fmi2", "faulty_fmi2"),
     "offers only co-simulation"),
    (lambda t, f: t.replace('inputs = ["u1", "u2", "u3", "u4"]', 'inputs = ["u1", "u2", "u3"]'),
     "plant.inputs: expected one input per state"),
])
def test_bad_fmu_scenarios_are_one_line_errors(fmu_dir, tmp_path, edit, fragment):
    fmu = fmu_dir["four_state_fmi2"]
    path = scenario_file(tmp_path, fmu, duration=1.0)
    path.write_text(edit(path.read_text(), fmu))
    res = cli("run", str(path), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert fragment in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not leftovers(tmp_path)


def test_fmu_build_and_info_from_the_installed_package(tmp_path):
    """Run from outside the repository, with no PYTHONPATH: the installed package builds its FMUs."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = lambda *a: subprocess.run([sys.executable, "-m", "cosim.cli", *a], capture_output=True, text=True,
                                    cwd=tmp_path, env=env)
    res = run("fmu", "build", "rigid_body_fmi2", "--out", "built")
    assert res.returncode == 0, res.stderr
    fmu = tmp_path / "built" / "rigid_body_fmi2.fmu"
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu)) == []
    info = run("fmu", "info", str(fmu))
    assert info.returncode == 0
    for word in ("FMI 2.0", "co-simulation", "model exchange", "canGetAndSetFMUstate", "w1", "rad/s"):
        assert word in info.stdout
    bad = run("fmu", "info", "nope.fmu")
    assert bad.returncode == 2 and "nope.fmu does not exist" in bad.stderr
    unknown = run("fmu", "build", "nonsense", "--out", "built")
    assert unknown.returncode == 2 and "four_state_fmi2" in unknown.stderr
