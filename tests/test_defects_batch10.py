"""Issue 29, items 10 and 32: ``reproduce`` stopped by SIGTERM ends as ``compare`` does (a message, exit 130),
and without a terminal it prints one line per phase with the time elapsed."""

import queue
import re
import signal
import subprocess
import sys
import threading
import time

# --exact: these tests are about the phase lines and the signals, which the screened search prints and
# honours alike; at 8 candidates the screened search re-scores all of them exactly anyway, so without it
# the child compiled the screening block loops of three networks as well (1073 s of a cold CI run).
SMALL = ["--candidates", "8", "--horizon", "2", "--workers", "1", "--exact"]


def _start(tmp_path, *args):
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "reproduce", *args, "--out", str(tmp_path / "r")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True)
    reader.start()
    proc.reader = reader
    return proc, lines


def _wait_for(lines, pattern, seen, timeout=240.0):
    """Collect stderr lines until one matches ``pattern``; ``seen`` gets every line."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            continue
        seen.append(line.rstrip("\n"))
        if re.search(pattern, line):
            return True
    return False


def _finish(proc, lines, seen):
    out = proc.stdout.read()
    proc.wait(timeout=120)
    proc.reader.join(timeout=10)
    while not lines.empty():
        seen.append(lines.get().rstrip("\n"))
    return out


def test_without_a_terminal_reproduce_prints_a_line_per_phase(tmp_path):
    proc, lines = _start(tmp_path, *SMALL, "--runs", "2")
    seen = []
    _wait_for(lines, r"reproduce: done", seen)
    out = _finish(proc, lines, seen)
    assert proc.returncode == 0, "\n".join(seen)
    phases = [line for line in seen if line.startswith("lbkan-fmu: reproduce: ")]
    pattern = r"lbkan-fmu: reproduce: {} \(\d+\.\d s elapsed\)"
    expected = [*(f"{k}: searching 8 candidates θ̂\\(0\\), J over 2 s" for k in ("lbkan", "lbdnn", "lblstm")),
                "runs: 2 seeds x 3 networks", "done"]
    assert len(phases) == len(expected), phases
    for line, what in zip(phases, expected):
        assert re.fullmatch(pattern.format(what), line), line
    elapsed = [float(re.search(r"\((\d+\.\d) s elapsed", line).group(1)) for line in phases]
    assert elapsed == sorted(elapsed)
    assert "Table I, reproduced" in out


def test_sigterm_during_a_search_ends_with_a_message_and_130(tmp_path):
    proc, lines = _start(tmp_path, "--candidates", "200000", "--horizon", "60", "--workers", "1", "--runs", "2")
    seen = []
    try:
        _wait_for(lines, r"lbkan: searching", seen)
        time.sleep(2.0)                          # inside the search
    finally:
        proc.send_signal(signal.SIGTERM)
    _finish(proc, lines, seen)
    assert proc.returncode == 130, "\n".join(seen)
    assert seen[-1] == "lbkan-fmu: interrupted: the lbkan search was stopped by SIGTERM; nothing kept; no table written"
    assert not list((tmp_path / "r").glob("init-*.npz"))


def test_sigterm_during_the_runs_ends_as_compare_does(tmp_path):
    proc, lines = _start(tmp_path, *SMALL, "--runs", "40")
    seen = []
    try:
        _wait_for(lines, r"reproduce: runs:", seen)
        time.sleep(3.0)                          # a few of the 120 runs of 100 s are done
    finally:
        proc.send_signal(signal.SIGTERM)
    _finish(proc, lines, seen)
    assert proc.returncode == 130, "\n".join(seen)
    assert re.fullmatch(rf"lbkan-fmu: interrupted: \d+ of 120 runs done, kept in {tmp_path / 'r'}/ with the init "
                        rf"files; no table written", seen[-1]), seen[-1]
    assert len(list((tmp_path / "r").glob("init-*.npz"))) == 3 and not (tmp_path / "r" / "table1.md").exists()
