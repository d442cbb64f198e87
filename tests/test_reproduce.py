"""``lbkan-fmu init-search``, ``--init`` and ``reproduce --quick`` through the command line."""

import csv
import json
import subprocess
import sys

import numpy as np


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_init_search_then_run_from_it(tmp_path):
    init = tmp_path / "kan.npz"
    res = cli("init-search", "--controller", "lbkan", "--candidates", "8", "--horizon", "1", "--out", str(init))
    assert res.returncode == 0, res.stderr
    assert "best" in res.stdout and "median" in res.stdout
    res = cli("run", "--duration", "1", "--init", str(init), "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    theta0 = np.load(tmp_path / "r" / "snapshots.npz")["theta"][0]
    assert theta0.shape == (576,)
    # The file for the KAN given to the DNN's compare: a one-line error naming both architectures.
    dnn = tmp_path / "dnn.npz"
    assert cli("init-search", "--controller", "lbdnn", "--candidates", "4", "--horizon", "0.5",
               "--out", str(dnn)).returncode == 0
    (tmp_path / "s.toml").write_text(f'[controller.lbkan]\ninit = "{dnn}"\n')
    res = cli("run", str(tmp_path / "s.toml"), "--duration", "1", "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and "lbdnn" in res.stderr and "lbkan" in res.stderr and "Traceback" not in res.stderr
    res = cli("run", "--init", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "y"))
    assert res.returncode == 2 and "missing.npz" in res.stderr


def test_reproduce_quick_writes_table_one(tmp_path):
    res = cli("reproduce", "--quick", "--out", str(tmp_path / "rep"))
    assert res.returncode == 0, res.stdout + res.stderr
    assert "paper" in res.stdout and "KAN" in res.stdout
    out = tmp_path / "rep"
    for name in ("table1.md", "table1.csv", "summary.csv", "summary.json",
                 "init-lbkan.npz", "init-lbdnn.npz", "init-lblstm.npz"):
        assert (out / name).exists(), name
    rows = list(csv.DictReader(open(out / "table1.csv")))
    assert [r["network"] for r in rows] == ["KAN", "DNN", "LSTM"] and all(r["runs"] == "3" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert {r["seed"] for r in summary["runs"]} == {0, 1, 2}
