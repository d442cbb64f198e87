"""Issue 29, item 29: a disk that fills during a run leaves no empty part files and no folder without a
summary.  The choice: the partial files are removed (they cannot be assembled without as much space
again) and ``summary.json`` says why the run has no results.

The full disk is simulated: the part files' writer is one whose writes reach the file's buffer but whose
flush and close fail with ENOSPC, as on a real full disk.
"""

import errno
import json

import pytest

from cosim.cli import main
from cosim.storage import chunks


class _FullDisk:
    """A part file on a disk with no space left: buffered, and every flush (and the close's) fails."""

    def __init__(self, path):
        self.f = open(path, "wb")

    def _full(self):
        raise OSError(errno.ENOSPC, "No space left on device")

    def write(self, data):
        return len(data)                    # into the buffer

    def flush(self):
        self._full()

    def close(self):
        self.f.close()
        self._full()

    def fileno(self):
        return self.f.fileno()


@pytest.fixture
def full_disk(monkeypatch):
    monkeypatch.setattr(chunks.ChunkWriter, "_open", lambda self, path: _FullDisk(path))


def test_a_run_on_a_full_disk_leaves_a_summary_saying_why_and_no_parts(full_disk, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--duration", "0.2", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == (f"lbkan-fmu: run failed: {out}: cannot write the time series (No space left on device); "
                   f"{out / 'summary.json'} says so")
    assert not (out / ".parts").exists()
    assert sorted(p.name for p in out.iterdir() if p.name != ".lock") == ["summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["status"], summary["samples_kept"], summary["seed"]) == ("failed", 0, 0)
    assert summary["message"] == f"{out}: cannot write the time series (No space left on device)"


def test_a_sweep_run_on_a_full_disk_is_a_failed_row_and_leaves_no_parts(full_disk, tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "--duration", "0.2", "--workers", "1", "--out", str(out)]) == 1
    (row,) = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert row["status"] == "failed" and "No space left on device" in row["message"]
    assert not list(out.rglob(".parts")) and not list(out.rglob(".*.tmp"))
    assert [p.name for p in (out / "runs" / "lbkan" / "seed0").iterdir()] == ["summary.json"]
