"""Issue 29, item 2: who may write into an output folder.

A folder holding results of another kind (a run's, a sweep's, a batch's) or of
another scenario is refused unless ``--force``; a repeat of the same ``run``
(the same resolved scenario.toml, seed included) replaces it and says so;
every writer honours the lock of a writer in progress.
"""

import json
import subprocess
import sys

import numpy as np

from cosim.cli import main

SHORT = ["--duration", "0.2"]


def _run(capsys, out, *args):
    code = main(["run", *SHORT, "--out", str(out), *args])
    err = capsys.readouterr().err
    return code, err


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def test_a_repeat_of_the_same_run_replaces_its_folder_and_says_so(tmp_path, capsys):
    out = tmp_path / "r"
    assert _run(capsys, out, "--seed", "3")[0] == 0
    (out / "explain.md").write_text("stale")           # a file derived from the earlier results
    code, err = _run(capsys, out, "--seed", "3")
    assert code == 0
    assert f"{out}: replacing the earlier run of the same scenario and seed" in err
    assert _summary(out)["seed"] == 3 and not (out / "explain.md").exists()
    assert "seed = 3" in (out / "scenario.toml").read_text()       # the resolved scenario names the seed


def test_a_run_of_another_seed_or_scenario_is_refused_unless_forced(tmp_path, capsys):
    out = tmp_path / "r"
    assert _run(capsys, out, "--seed", "0")[0] == 0
    before = (out / "timeseries.npz").read_bytes()
    code, err = _run(capsys, out, "--seed", "1")
    assert code == 2
    assert err.strip() == (f"lbkan-fmu: error: {out}: holds another run (a different scenario or seed); "
                           f"use another --out, or --force to replace it")
    assert _summary(out)["seed"] == 0 and (out / "timeseries.npz").read_bytes() == before
    code, err = _run(capsys, out, "--seed", "1", "--force")
    assert code == 0 and "replacing" not in err
    assert _summary(out)["seed"] == 1


def _sweep(capsys, out, *args):
    code = main(["sweep", *SHORT, "--set", "controller.lbkan.gamma=1,2", "--workers", "1", "--out", str(out),
                 *args])
    return code, capsys.readouterr().err


def test_a_run_into_a_sweep_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    assert _sweep(capsys, out)[0] == 0
    summary = (out / "summary.json").read_text()
    code, err = _run(capsys, out)
    assert code == 2
    assert err.strip() == (f"lbkan-fmu: error: {out}: holds a sweep; a run is refused there "
                           f"(use another --out, or --force to replace it)")
    assert (out / "summary.json").read_text() == summary and not (out / "timeseries.npz").exists()


#: What a sweep in progress holds: an flock on DIR/.lock naming its pid (cosim.storage.folders.Lock).
HOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1] + "/.lock", os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
os.pwrite(fd, f"{os.getpid()} sweep".encode(), 0)
print("locked", flush=True)
sys.stdin.read()
"""


def test_a_run_honours_the_lock_of_a_sweep_in_progress(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        code, err = _run(capsys, out, "--force")
    finally:
        holder.stdin.close()
        holder.wait()
    assert code == 2
    assert err.strip() == f"lbkan-fmu: error: {out}: another sweep (pid {holder.pid}) is writing into this folder"
    assert not (out / "summary.json").exists()


def test_a_sweep_or_compare_into_a_run_folder_is_refused_unless_forced(tmp_path, capsys):
    out = tmp_path / "r"
    assert _run(capsys, out)[0] == 0
    summary = (out / "summary.json").read_text()
    code, err = _sweep(capsys, out)
    assert code == 2
    assert err.strip() == (f"lbkan-fmu: error: {out}: holds a run's results (timeseries.npz, summary.json); "
                           f"a batch is refused there (use another --out, or --force to replace them)")
    assert main(["compare", *SHORT, "--runs", "1", "--controllers", "lqr", "--out", str(out)]) == 2
    assert "holds a run's results" in capsys.readouterr().err
    assert (out / "summary.json").read_text() == summary
    code, err = _sweep(capsys, out, "--force")
    assert code == 0, err
    # the run's files are gone, not left beside the sweep's
    assert not (out / "timeseries.npz").exists() and not (out / "snapshots.npz").exists()
    assert "axes" in _summary(out) and len((out / "runs.csv").read_text().splitlines()) == 3


def test_reproduce_into_a_folder_with_results_is_refused_before_its_searches(tmp_path, capsys):
    out = tmp_path / "r"
    assert _run(capsys, out)[0] == 0
    code = main(["reproduce", "--quick", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == (f"lbkan-fmu: error: {out}: holds a run's results; reproduce is refused there "
                           f"(use another --out, or --force to replace it)")
    assert not list(out.glob("init-*.npz")) and np.load(out / "timeseries.npz")["t"].size
