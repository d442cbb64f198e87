"""Issue 29 item 17: an FMU whose zip holds a member name twice is accepted (the last entry wins, as
``unzip -o`` and fmpy leave it); every other archive check still holds."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits, extract_fmu
from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus("fmi3/Dahlquist.fmu")
FMU_DIR = REFERENCE.folder or Path("/nonexistent")
DAHLQUIST = FMU_DIR / "fmi3" / "Dahlquist.fmu"
pytestmark = pytest.mark.filterwarnings("ignore:Duplicate name:UserWarning")   # zipfile warns as it writes them
needs_fmus = REFERENCE.skipif()


def rezip_with_duplicate(src: Path, dst: Path, member: str, first: bytes | None = None) -> Path:
    """``src`` re-zipped into ``dst`` with ``member`` written twice: ``first`` (default: its own bytes) and then
    its real content."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == member:
                zout.writestr(info.filename, data if first is None else first)
            zout.writestr(info, data)
    with zipfile.ZipFile(dst) as zf:
        assert [i.filename for i in zf.infolist()].count(member) == 2
    return dst


@needs_fmus
def test_duplicate_member_runs_and_last_entry_wins(tmp_path):
    fmu = rezip_with_duplicate(DAHLQUIST, tmp_path / "Dahlquist.fmu", "modelDescription.xml",
                               first=b"<not a model description")
    scen = tmp_path / "dahlquist.toml"
    scen.write_text(f'[run]\nduration = 1.0\nstep = 0.1\nsteady_from = 0.5\n\n[plant]\nkind = "fmu"\nfmu = "{fmu}"\n'
                    'interface = "cs"\nx0 = "fmu"\nobserve = ["x"]\n\n[controller]\nkind = "none"\n')
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scen), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=ROOT, timeout=300,
                         env={k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"})
    assert res.returncode == 0, res.stderr
    assert "File exists" not in res.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "truncated" and summary["steps"] == 10, summary   # reached the end time


@needs_fmus
def test_identical_duplicate_extracts_once(tmp_path, monkeypatch):
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    fmu = rezip_with_duplicate(DAHLQUIST, tmp_path / "D.fmu", "modelDescription.xml")
    root = extract_fmu(fmu)
    with zipfile.ZipFile(DAHLQUIST) as zf:
        assert (root / "modelDescription.xml").read_bytes() == zf.read("modelDescription.xml")


def test_duplicates_keep_the_other_checks(tmp_path, monkeypatch):
    work = tmp_path / "tmp"
    work.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(work))
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("a.txt", b"x")
        zf.writestr("a.txt", b"y")
        zf.writestr("../evil.txt", b"z")
    with pytest.raises(ConfigError, match=r"'\.\./evil\.txt' has a '\.\.' component"):
        extract_fmu(bad)
    big = tmp_path / "big.fmu"
    with zipfile.ZipFile(big, "w") as zf:
        zf.writestr("a.bin", b"\0" * 600)
        zf.writestr("a.bin", b"\0" * 600)
    with pytest.raises(ConfigError, match="would extract to 1200 bytes"):
        extract_fmu(big, ArchiveLimits(max_total_bytes=1000))
    assert list(work.iterdir()) == []
    last = tmp_path / "last.fmu"
    with zipfile.ZipFile(last, "w") as zf:
        zf.writestr("d/a.txt", b"first")
        zf.writestr("d/b.txt", b"b")
        zf.writestr("d/a.txt", b"second")
    root = extract_fmu(last)
    assert (root / "d" / "a.txt").read_bytes() == b"second" and (root / "d" / "b.txt").read_bytes() == b"b"
