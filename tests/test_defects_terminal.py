"""Issue 29, item 28: standard output closed early (``| head -1``) ends the CLI quietly.

A reader that has gone (``head`` after its line) makes the next write fail
with EPIPE; Python ignores SIGPIPE, so that was a ``BrokenPipeError``
traceback.  The CLI now exits 141 (128 + SIGPIPE, what the shell reports for
``yes | head -1``) with nothing on stderr, and what it had already written to
disk stays there.  The pipe is a real one whose reading end is closed before
the command writes (as ``head`` does once it has its line), so the failure
is certain, not a race with the reader.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import EXIT_STDOUT_CLOSED
from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi2/BouncingBall.fmu")


def into_closed_pipe(*args, timeout=300):
    """``lbkan-fmu ARGS`` with stdout a pipe nobody reads any more: (exit status, stderr)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run([sys.executable, "-m", "cosim.cli", *args], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=timeout)
    finally:
        os.close(write_end)
    return proc.returncode, proc.stderr


def test_exit_status_is_128_plus_sigpipe():
    assert EXIT_STDOUT_CLOSED == 141


@REFERENCE.skipif()
def test_fmu_info_into_a_closed_pipe_is_quiet():
    code, err = into_closed_pipe("fmu", "info", str(REFERENCE.folder / "fmi2" / "BouncingBall.fmu"))
    assert (code, err) == (141, "")


def test_compare_into_a_closed_pipe_is_quiet_and_keeps_its_results(tmp_path):
    out = tmp_path / "cmp"
    code, err = into_closed_pipe("compare", "--runs", "2", "--controllers", "lqr", "--duration", "0.5",
                                 "--out", str(out))
    assert code == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    summary = json.loads((out / "summary.json").read_text())   # written before the table met the closed pipe
    assert len(summary["runs"]) == 2 and (out / "runs.csv").is_file(), summary["runs"]

