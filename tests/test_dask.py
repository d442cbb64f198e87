"""``--executor dask``: a LocalCluster, and a scheduler + two workers started with the dask command-line tools,
give the same runs.csv as the local pool (timing aside); an unreachable scheduler is a one-line error."""

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

SWEEP = ["--set", "controller.lbkan.gamma=2,10", "--controllers", "lbkan,lblstm", "--runs", "3", "--duration", "0.5"]


def sweep(out, *extra):
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *SWEEP, *extra, "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with open(Path(out) / "runs.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    return sweep(tmp_path_factory.mktemp("local"), "--workers", "2")


def test_a_local_cluster_gives_the_local_pools_rows(local, tmp_path):
    rows = sweep(tmp_path, "--executor", "dask", "--workers", "2")
    assert len(rows) == 2 * 3 + 3
    assert rows == local


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_command() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [shutil.which("dask") or "dask"]


@pytest.mark.slow
def test_a_scheduler_and_two_worker_processes_give_the_same_rows(local, tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = _dask_command()
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0", "--no-show"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                              start_new_session=True)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                           "--no-dashboard", "--local-directory", str(tmp_path / "dask")],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                                          start_new_session=True))
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            assert len(client.scheduler_info()["workers"]) == 2
        rows = sweep(tmp_path / "out", "--executor", "dask", "--scheduler", address)
        assert rows == local
    finally:
        for p in procs:                       # each in its own session: its group holds its children
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 30
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    port = _free_port()                       # nothing listens there
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "--duration", "0.1", "--executor", "dask",
                          "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "cannot reach the Dask scheduler" in res.stderr and len(res.stderr.strip().splitlines()) == 1
