"""Issue 30, "no module over 400 lines": every Python module of the four packages."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")
LIMIT = 400


def _modules():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def test_the_packages_have_modules():
    names = {p.relative_to(ROOT).as_posix() for p in _modules()}
    # The two split for this rule, and their new halves, are among those read.
    assert {"cosim/cli/__init__.py", "cosim/cli/tools.py", "lbkan_fmu/networks/kan_batch.py",
            "lbkan_fmu/networks/kan_batch_features.py"} <= names


def test_no_module_over_400_lines():
    long = {p.relative_to(ROOT).as_posix(): n for p in _modules()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > LIMIT}
    assert long == {}, f"modules over {LIMIT} lines (split them along a seam): {long}"
