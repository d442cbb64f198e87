"""A sweep killed, resumed, interrupted or run twice into one folder (the issue's reproductions)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests.child_signals import sigint_default

#: 40 runs of 2 s each on one worker: a few seconds, long enough to be killed half-way.
SWEEP = ["--set", "controller.lbkan.gamma=2,10", "--controllers", "lbkan,lbdnn", "--runs", "10",
         "--duration", "2", "--workers", "1"]
TIMING = ("wall_s",)


def start(out, *extra):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", *SWEEP, *extra, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)


def run(out, *extra):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", *SWEEP, *extra, "--out", str(out)],
                          capture_output=True, text=True)


def finished(out) -> int:
    path = Path(out) / "runs.jsonl"
    return path.read_text().count("\n") if path.is_file() else 0


def wait_for(out, n, proc, limit=120.0):
    deadline = time.monotonic() + limit
    while finished(out) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)


def table(out):
    with open(Path(out) / "runs.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def processes_of(out) -> list[int]:
    """Processes whose command line names ``out`` (the sweep and its forked workers)."""
    pids = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and str(out).encode() in (p / "cmdline").read_bytes():
                pids.append(int(p.name))
        except OSError:
            pass
    return pids


def no_processes_left(out, limit=5.0) -> bool:
    deadline = time.monotonic() + limit
    while processes_of(out) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not processes_of(out)


def temporaries(out) -> list:
    return [p for p in Path(out).rglob("*") if p.name.endswith(".tmp") or p.name == ".tmp"
            or p.name.startswith("lbkan-fmu-run-")]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    res = run(out)
    assert res.returncode == 0, res.stderr
    return table(out)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the processes")
def test_kill_9_then_resume_equals_an_uninterrupted_sweep(reference, tmp_path):
    proc = start(tmp_path)
    wait_for(tmp_path, 12, proc)
    proc.kill()                                  # SIGKILL: no handler runs, the workers die with it
    proc.wait()
    assert no_processes_left(tmp_path)
    done_before = finished(tmp_path)
    assert 12 <= done_before < 40
    res = run(tmp_path, "--resume")
    assert res.returncode == 0, res.stderr
    assert f"{done_before} from before" in res.stdout or f"{done_before - 1} from before" in res.stdout
    after = table(tmp_path)
    assert [r["id"] for r in after] == [r["id"] for r in reference]       # none lost, none twice
    assert after == reference                                             # metrics bit for bit (repr)
    assert not temporaries(tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["runs"] == [r["id"] for r in reference]
    # every run folder is whole
    for r in after:
        assert {p.name for p in (tmp_path / "runs" / r["id"]).iterdir()} == \
            {"summary.json", "timeseries.npz", "snapshots.npz", "scenario.toml"}


def test_a_second_sweep_into_a_folder_in_use_is_refused(tmp_path):
    proc = start(tmp_path, "--duration", "60")          # 40 runs of 60 s: busy while the second one starts
    try:
        wait_for(tmp_path, 1, proc)
        second = run(tmp_path, "--force")
        assert second.returncode == 2
        assert "another sweep" in second.stderr and f"pid {proc.pid}" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
    finally:
        proc.kill()
        proc.wait()


def test_a_stale_folder_is_refused_without_resume_or_force(reference, tmp_path):
    short = ["--duration", "0.2", "--runs", "2"]
    assert run(tmp_path, *short).returncode == 0
    again = run(tmp_path, *short)
    assert again.returncode == 2 and "--resume" in again.stderr and "--force" in again.stderr
    other = run(tmp_path, "--duration", "0.3", "--runs", "2", "--resume")
    assert other.returncode == 2 and "another sweep" in other.stderr
    forced = run(tmp_path, "--duration", "0.3", "--runs", "2", "--force")
    assert forced.returncode == 0, forced.stderr
    assert len(table(tmp_path)) == 2 * 2 + 2
    # a compare folder counts too, and so does a compare into a sweep's folder
    cmp_ = subprocess.run([sys.executable, "-m", "cosim.cli", "compare", "--duration", "0.2", "--runs", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert cmp_.returncode == 2 and "--force" in cmp_.stderr


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupt_stops_the_runs_keeps_the_finished_ones_and_plot_draws_them(how, tmp_path):
    proc = start(tmp_path)
    wait_for(tmp_path, 6, proc)
    proc.send_signal(how)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert no_processes_left(tmp_path)
    assert not temporaries(tmp_path)
    rows = table(tmp_path)
    assert 6 <= len(rows) < 40
    with open(tmp_path / "summary.csv", newline="") as fh:
        groups = list(csv.DictReader(fh))
    assert sum(int(g["runs"]) for g in groups) == len(rows)
    assert json.loads((tmp_path / "summary.json").read_text())["interrupted"] is True
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "plot", str(tmp_path)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert any("sweep_rms_f_vs_controller_lbkan_gamma.png" in line for line in res.stdout.splitlines())
