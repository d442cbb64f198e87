"""Where the tests find the Reference FMUs (issue 29, item 31): ``$LBKAN_FMU_DIR`` first, as the CLI
reads it (the folder holding ``fmi2/`` and ``fmi3/``), else ``../shared/fmus/reference-fmus``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.fmu_access import SHARED_REFERENCE_FMUS, reference_fmus

ROOT = Path(__file__).resolve().parents[1]


def fake_copy(folder: Path) -> Path:
    """A folder laid out as the Reference FMUs' release (the resolver looks at paths, not contents)."""
    for sub in ("fmi2", "fmi3"):
        (folder / sub).mkdir(parents=True)
    (folder / "fmi3" / "StateSpace.fmu").write_bytes(b"")
    return folder


def test_lbkan_fmu_dir_is_taken_before_the_shared_folder(tmp_path):
    copy = fake_copy(tmp_path / "elsewhere" / "Reference-FMUs")
    shared = fake_copy(tmp_path / "shared")
    found = reference_fmus(environ={"LBKAN_FMU_DIR": str(copy)}, shared=shared)
    assert found.folder == copy and found.reason == ""
    assert reference_fmus("fmi3/StateSpace.fmu", environ={"LBKAN_FMU_DIR": str(copy)}, shared=shared).folder == copy
    # Without the variable, the shared folder; with one that lacks the FMU asked for, the shared folder too.
    assert reference_fmus(environ={}, shared=shared).folder == shared
    assert reference_fmus("fmi3/Stair.fmu", environ={"LBKAN_FMU_DIR": str(copy)},
                          shared=fake_copy(tmp_path / "s2")).folder is None


def test_neither_place_skips_naming_both(tmp_path):
    nowhere = tmp_path / "nowhere"
    found = reference_fmus("fmi3/StateSpace.fmu", environ={"LBKAN_FMU_DIR": str(tmp_path / "env")}, shared=nowhere)
    assert found.folder is None
    assert f"LBKAN_FMU_DIR={tmp_path / 'env'}" in found.reason and str(nowhere) in found.reason
    assert "fmi3/StateSpace.fmu" in found.reason
    unset = reference_fmus(environ={}, shared=nowhere)
    assert "LBKAN_FMU_DIR (not set)" in unset.reason and str(nowhere) in unset.reason
    mark = unset.skipif()
    assert mark.args == (True,) and mark.kwargs["reason"] == unset.reason
    assert reference_fmus(environ={}, shared=fake_copy(tmp_path / "s")).skipif().args == (False,)


def test_the_reference_fmu_test_modules_take_lbkan_fmu_dir(tmp_path):
    """Every module that runs the Reference FMUs resolves its folder through the one helper."""
    copy = os.path.realpath(fake_copy(tmp_path / "copy"))
    modules = ["test_reference_fmus", "test_reference_fmus_errors", "test_reference_fmus_closed_loop"]
    code = "; ".join(f"import tests.{m} as m; print(m.FMU_DIR, m.pytestmark.args)" for m in modules)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120,
                         env={**os.environ, "LBKAN_FMU_DIR": copy})
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines() == [f"{copy} (False,)"] * 3
    # No test module names the shared folder itself: the one place is tests/fmu_access.py.
    needle = '"shared" / ' + '"fmus"'
    assert [p.name for p in (ROOT / "tests").glob("*.py") if needle in p.read_text()] == ["fmu_access.py"]
    assert SHARED_REFERENCE_FMUS.parts[-3:] == ("shared", "fmus", "reference-fmus")
