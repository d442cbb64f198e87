"""``lbkan-fmu compare``: same scenarios for every controller, worker-count independence, bad input."""

import json
import subprocess
import sys

import pytest

from cosim.config import scenario as sc
from cosim.studies.compare import compare


@pytest.fixture(scope="module")
def short():
    return sc.Scenario().replace(run__duration=2.0, run__steady_from=1.0)


def test_results_do_not_depend_on_the_worker_count(short, tmp_path):
    kinds = ["lbkan", "lbdnn", "lblstm", "lqr"]
    one = compare(short, kinds, 3, 10, 1, tmp_path / "w1")
    two = compare(short, kinds, 3, 10, 2, tmp_path / "w2")
    strip = lambda runs: [{k: r[k] for k in ("controller", "seed", "rms_e", "rms_f", "rms_e_ss", "steps")}
                          for r in runs]
    assert strip(one.runs) == strip(two.runs)
    assert [r["controller"] for r in one.table] == kinds
    for name in ("summary.csv", "summary.json", "scenario.toml"):
        assert (tmp_path / "w1" / name).exists()
    for kind in kinds:
        for seed in (10, 11, 12):
            folder = tmp_path / "w1" / "runs" / kind / f"seed{seed}"
            assert {p.name for p in folder.iterdir()} == {"summary.json", "timeseries.npz", "snapshots.npz", "scenario.toml"}
            assert sc.load(folder / "scenario.toml").controller.kind == kind
            loop = json.loads((folder / "summary.json").read_text())["loop"]
            assert loop == "fused", (kind, loop)          # the LQR too: a compiled linear law


def test_every_controller_sees_the_same_initial_state_and_trajectory(short, tmp_path):
    res = compare(short, ["lbkan", "lqr", "lblstm"], 2, 3, 2, tmp_path)
    by_seed = {}
    for kind in ("lbkan", "lqr", "lblstm"):
        for seed in (3, 4):
            s = json.loads((tmp_path / "runs" / kind / f"seed{seed}" / "summary.json").read_text())
            by_seed.setdefault(seed, set()).add(json.dumps([s["x0"], s["reference"]]))
    assert all(len(v) == 1 for v in by_seed.values())
    # "% lower than" only between estimators (issue 14): the LQR makes no estimate of f.
    assert res.improvement.keys() == {"lblstm"}


def test_adaptive_controllers_track_comparably_and_lqr_worse(short, tmp_path):
    res = compare(short.replace(run__duration=20.0, run__steady_from=10.0), ["lbkan", "lbdnn", "lblstm", "lqr"],
                  2, 0, 2, tmp_path)
    ss = {r["controller"]: r["rms_e_ss_mean"] for r in res.table}
    adaptive = [ss["lbkan"], ss["lbdnn"], ss["lblstm"]]
    assert max(adaptive) < 0.3 and ss["lqr"] > 2 * max(adaptive)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "compare", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args,fragment", [
    (["--controllers", "lbkan,nope"], "unknown controller 'nope'; valid: lbkan, lbdnn, lblstm, lqr"),
    (["--runs", "0"], "expected a positive integer"),
    (["--workers", "-2"], "expected a positive integer"),
    (["--controllers", "lbkan,lbkan"], "expected distinct names"),
])
def test_bad_arguments_are_usage_errors(args, fragment, tmp_path):
    res = cli(*args, "--out", str(tmp_path))
    assert res.returncode == 2 and fragment in res.stderr and "Traceback" not in res.stderr
