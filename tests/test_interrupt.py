"""SIGINT / SIGTERM stop a run at its next chunk: exit 130, the samples so far on disk, status interrupted."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.storage.names import SUMMARY, TIMESERIES
from tests.child_signals import sigint_default

PARTS = ".parts"


def start_run(out: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "--out", str(out), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)


def wait_until_running(proc, out: Path, timeout: float = 240.0) -> None:
    """Until the first chunk is on disk (the JIT compile of a cold cache comes before it)."""
    part = out / PARTS / f"{TIMESERIES}.t"
    deadline = time.monotonic() + timeout
    while not (part.is_file() and part.stat().st_size > 0):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run did not start"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_two_seconds_into_a_long_run(tmp_path, sig):
    out = tmp_path / "run"
    proc = start_run(out, "--duration", "1e5")
    wait_until_running(proc, out)
    time.sleep(2.0)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    assert "INTERRUPTED" in stdout
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "interrupted"
    assert summary["message"].startswith(f"stopped by {sig.name}")
    steps = summary["steps"]
    assert 0 < steps < 10**8                       # some of the 10^8 steps, not all
    assert summary["t_end"] == pytest.approx(steps * 1e-3)
    with np.load(out / TIMESERIES) as z:           # the samples so far: every 10th step up to the stop
        t = z["t"]
        assert z["x"].shape == (len(t), 4)
    assert len(t) == -(-steps // 10)
    np.testing.assert_allclose(t, np.arange(len(t)) * 0.01, rtol=0, atol=1e-9)
    assert np.isfinite(summary["rms_e"]) and summary["theta_norm_max"] <= 5.0 + 1e-9
    assert not (out / PARTS).exists()


def test_the_interrupted_folder_reads_like_any_run(tmp_path):
    from cosim.storage.run_folder import Run

    out = tmp_path / "run"
    proc = start_run(out, "--duration", "1e4", "--decimate", "100")
    wait_until_running(proc, out)
    os.kill(proc.pid, signal.SIGINT)
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    run = Run(out)
    assert run.status == "interrupted" and run.e_norm().shape == run.ts["t"].shape


def test_sigint_stops_an_fmu_run_in_its_child_process(tmp_path, built):
    """The FMU plant runs in a child: the parent passes the stop on, the child writes what it did."""
    scenario = tmp_path / "fmu.toml"
    text = (Path(__file__).resolve().parent.parent / "scenarios" / "four_state_fmi2_cs.toml").read_text()
    scenario.write_text(text.replace('"../fmus-build/four_state_fmi2.fmu"', json.dumps(str(built["four_state_fmi2"]))))
    out = tmp_path / "run"
    proc = start_run(out, str(scenario), "--duration", "1e5")
    wait_until_running(proc, out)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "interrupted" and 0 < summary["steps"] < 10**8
    with np.load(out / TIMESERIES) as z:
        assert len(z["t"]) == -(-summary["steps"] // 10)


def test_sigint_stops_init_search_at_its_next_block(tmp_path):
    out = tmp_path / "init.npz"
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "init-search", "--controller", "lbkan",
                             "--candidates", "100000", "--horizon", "2", "--workers", "1", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    time.sleep(8.0)                 # imports, the JIT cache, some blocks
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    assert "no initialisation file written" in stderr or stderr.strip() == "lbkan-fmu: interrupted"
    assert not out.exists()


@pytest.mark.parametrize("fast", [True, False])
def test_a_signal_in_process_stops_at_a_chunk_boundary_and_is_forgotten_after(fast):
    import threading

    from cosim.config import scenario as sc
    from cosim.loop import stop
    from cosim.run.runner import execute

    scen = sc.Scenario().replace(run__duration=1e4, run__record_every=1000)
    execute(scen.replace(run__duration=0.01), 0, fast=fast)          # compiled before the clock starts
    with stop.handling():
        threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()
        summary = execute(scen, 0, fast=fast)[0]
    assert summary["status"] == "interrupted" and 0 < summary["steps"] < scen.run.n_steps
    assert summary["steps"] % (stop.CHUNK_STEPS if fast else stop.CHECK_EVERY) == 0
    assert execute(scen.replace(run__duration=0.5), 0, fast=fast)[0]["status"] == "truncated"
