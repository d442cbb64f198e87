"""``lbkan-fmu sweep``: axes and run ids, rows equal to single runs, failures, the pool, bad input."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from cosim.config import scenario as sc
from cosim.config.sweep import parse_values, plan
from cosim.errors import ConfigError
from cosim.run.pool import run_chunked
from cosim.run.runner import execute
from cosim.studies.compare import compare
from cosim.studies.sweep import Options, sweep

BASE = sc.Scenario().replace(run__duration=0.5, run__steady_from=0.25)
GAMMA = "controller.lbkan.gamma"


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *args], capture_output=True, text=True, **kw)


def rows(folder):
    with open(folder / "runs.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_set_values_are_toml_values():
    assert parse_values(GAMMA, "2,4.2,10") == [2, 4.2, 10]
    assert parse_values("w", "[[4,6,4,4],[4,8,4]]") == [[4, 6, 4, 4], [4, 8, 4]]
    assert parse_values("w", "[4,6,4],[4,8,4]") == [[4, 6, 4], [4, 8, 4]]
    assert parse_values("plant.integrator", "rk4,euler") == ["rk4", "euler"]
    assert parse_values("x", '"a b",true') == ["a b", True]


def test_an_axis_a_controller_does_not_read_does_not_multiply_its_runs():
    specs = plan(BASE, {GAMMA: [2, 4.2, 10]}, "product", ["lbkan", "lblstm"], [0, 1])
    assert sorted((s.controller, s.seed) for s in specs if s.controller == "lblstm") == [("lblstm", 0), ("lblstm", 1)]
    assert sum(s.controller == "lbkan" for s in specs) == 6
    assert len({s.id for s in specs}) == len(specs) == 8
    # The ids come from what each run uses: an extra axis of another controller changes none of them,
    # and 2 and 2.0 are the same gain.
    more = plan(BASE, {GAMMA: [2.0, 4.2, 10], "controller.lbdnn.gamma": [1, 3]}, "product",
                ["lbkan", "lblstm", "lbdnn"], [0, 1])
    assert {s.id for s in specs} <= {s.id for s in more}
    assert len(more) == 8 + 4


def test_product_and_zip():
    axes = {GAMMA: [2, 10], "controller.lbkan.grid_size": [5, 7]}
    assert len(plan(BASE, axes, "product", ["lbkan"], [0])) == 4
    zipped = plan(BASE, axes, "zip", ["lbkan"], [0])
    assert [dict(s.params) for s in zipped] == [{GAMMA: 2.0, "controller.lbkan.grid_size": 5},
                                                 {GAMMA: 10.0, "controller.lbkan.grid_size": 7}]
    with pytest.raises(ConfigError, match="unequal length"):
        plan(BASE, {GAMMA: [2, 10], "controller.lbkan.grid_size": [5]}, "zip", ["lbkan"], [0])


def test_each_row_equals_the_single_run_with_those_values(tmp_path):
    res = sweep(BASE, {GAMMA: [2, 10], "run.step": [0.001, 0.002]}, "product", ["lbkan", "lbdnn"], [3, 4],
                tmp_path / "s", Options(workers=2))
    assert len(res.rows) == 2 * 2 * 2 + 2 * 2 and not res.failed
    for r in res.rows:
        scen = BASE.replace(run__step=r["run.step"])
        if r["controller"] == "lbkan":
            scen = scen.replace(controller__lbkan=sc.KANConfig(gamma=r[GAMMA]))
        ref = execute(scen, r["seed"], kind=r["controller"])[0]
        for m in ("rms_e", "rms_f", "theta_norm_max"):
            assert r[m] == ref[m], (r["id"], m)
    table = rows(tmp_path / "s")
    assert [t["id"] for t in table] == [r["id"] for r in res.rows]
    assert all(float(t["rms_f"]) == r["rms_f"] for t, r in zip(table, res.rows))     # repr: bit for bit
    assert {t[GAMMA] for t in table if t["controller"] == "lbdnn"} == {""}
    with open(tmp_path / "s" / "summary.csv", newline="") as fh:
        groups = list(csv.DictReader(fh))
    assert len(groups) == 4 + 2 and all(g["count"] == "2" and g["failures"] == "0" for g in groups)
    g = next(g for g in groups if g["controller"] == "lbkan" and g[GAMMA] == "10.0" and g["run.step"] == "0.002")
    vals = sorted(r["rms_f"] for r in res.rows if r["controller"] == "lbkan" and r[GAMMA] == 10 and r["run.step"] == 0.002)
    assert float(g["rms_f_mean"]) == pytest.approx(sum(vals) / 2, rel=1e-15)
    assert float(g["rms_f_max"]) == vals[-1] and float(g["rms_f_median"]) == pytest.approx(sum(vals) / 2)
    assert g["rms_e_ss_mean"] != "" and all(g2["rms_e_ss_std"] != "" for g2 in groups)


def test_compare_is_the_sweep_without_axes(tmp_path):
    res = compare(BASE, ["lbkan", "lqr"], 2, 5, 2, tmp_path / "c")
    swept = sweep(BASE, {}, "product", ["lbkan", "lqr"], [5, 6], tmp_path / "s", Options(workers=1))
    strip = lambda rs: [{k: r[k] for k in ("id", "controller", "seed", "rms_e", "rms_f", "steps")} for r in rs]
    assert strip(res.runs) == strip(swept.rows)
    assert [r["id"] for r in swept.rows] == ["lbkan/seed5", "lbkan/seed6", "lqr/seed5", "lqr/seed6"]
    header = (tmp_path / "c" / "summary.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["controller", "runs", "completed", "count"] and "rms_f_median" in header


def test_a_diverged_or_timed_out_run_is_failed_and_the_sweep_goes_on(tmp_path):
    # 200 000 s takes far longer than the timeout, even in the compiled loop the LQR now runs in (~0.3 µs a step).
    res = sweep(BASE, {"controller.k_e": [1.0, 50_000.0], "run.duration": [0.3, 200_000.0]}, "zip", ["lqr"], [0, 1],
                tmp_path, Options(workers=2, timeout=3.0))
    by = {(r["controller.k_e"], r["seed"]): r for r in res.rows}
    assert len(by) == 4
    assert all(by[(1.0, s)]["status"] == "truncated" for s in (0, 1))
    assert all(by[(50_000.0, s)]["status"] == "failed" and "timed out after 3 s" in by[(50_000.0, s)]["message"]
               for s in (0, 1))
    wild = BASE.replace(run__step=0.5, run__duration=500.0)         # k_e h = 50: unstable, diverges
    div = sweep(wild, {"controller.k_e": [1.0, 100.0]}, "product", ["lbkan"], [0], tmp_path / "d", Options())
    assert [r["status"] for r in div.rows] == ["truncated", "failed"] and div.rows[1]["message"]
    assert (tmp_path / "d" / "runs" / div.rows[0]["id"] / "summary.json").is_file()


def _task(shared, i, progress=None):
    if i == 3:
        os.kill(os.getpid(), signal.SIGSEGV)
    if i == 5:
        time.sleep(30)
    return shared + i


def test_the_pool_isolates_a_crash_and_a_timeout_to_their_own_task(tmp_path):
    got = dict(run_chunked(_task, 100, [(i,) for i in range(12)], 2, timeout=1.0, tmp_root=tmp_path))
    assert sorted(got) == list(range(12))
    assert got[3].status == "crashed" and got[3].signal_name == "SIGSEGV"
    assert got[5].status == "timeout"
    assert {i: r.value for i, r in got.items() if i not in (3, 5)} == {i: 100 + i for i in range(12) if i not in (3, 5)}
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_table_in_the_scenario_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[run]\nduration = 0.3\n[sweep]\nmode = "zip"\ncontrollers = ["lbkan", "lbdnn"]\nruns = 2\n'
                 '"controller.lbkan.gamma" = [2, 10]\ncontroller.lbkan.grid_size = [5, 6]\n')
    res = cli(str(f), "--out", str(tmp_path / "o"), "--workers", "1")
    assert res.returncode == 0, res.stderr
    table = rows(tmp_path / "o")
    assert len(table) == 2 * 2 + 2
    assert {(t[GAMMA], t["controller.lbkan.grid_size"]) for t in table if t["controller"] == "lbkan"} == \
        {("2.0", "5"), ("10.0", "6")}
    # --set replaces the file's axis (zip still needs equal lengths)
    res = cli(str(f), "--set", "controller.lbkan.gamma=3", "--out", str(tmp_path / "o2"))
    assert res.returncode == 2 and "unequal length" in res.stderr


@pytest.mark.parametrize("args,fragment", [
    (["--set", "controller.lbkan.gama=2,3"], "no such scenario key; did you mean 'controller.lbkan.gamma'?"),
    (["--set", "controller.lbkan.grid_size=5,abc"], "controller.lbkan.grid_size"),
    (["--set", "run.step=fast"], "run.step"),
    (["--set", "controller.lbkan.gamma="], "no values (an empty sweep)"),
    (["--set", "gamma"], "expected KEY=V1,V2,..."),
    (["--zip", "--set", "controller.lbkan.gamma=2,3", "--set", "run.step=0.001"], "unequal length"),
    (["--set", "controller.lbkan=2"], "a whole table"),
    (["--keep", "some"], "invalid choice"),
])
def test_bad_input_is_a_one_line_error(args, fragment, tmp_path):
    res = cli("--duration", "0.1", *args, "--out", str(tmp_path / "o"))
    assert res.returncode == 2, res.stderr
    assert fragment in res.stderr and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
