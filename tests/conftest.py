"""Shared fixtures: the project's FMUs, built once per test session into a temporary folder.

Subprocesses import this tree: with no ``PYTHONPATH`` set, it is set to the
repository's root at the start of the session.  A child started from another
folder (``cwd=tmp_path``, or a console script such as ``dask worker``) would
otherwise import an installed copy of the package (CI installs one into its
virtual environment), whose kernels numba caches under that copy's path:
every loop such a test runs was compiled again, cold, beside this tree's (a
CI run's cache: 14 of its 55 ``cosim/loop`` entries were another copy's,
site-packages' or a stray ``PYTHONPATH``'s).  A ``PYTHONPATH`` set by
whoever runs the tests (a worktree of another commit) is left alone.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from fmus import build_all

ROOT = Path(__file__).resolve().parents[1]

if not os.environ.get("PYTHONPATH"):
    os.environ["PYTHONPATH"] = str(ROOT)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> dict[str, Path]:
    """``{name: path}`` of every FMU of :mod:`fmus`, built once (never inside the repository)."""
    return build_all(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="module")
def built(fmu_dir) -> dict[str, Path]:
    """The FMUs of :mod:`fmus` by name (the session's :func:`fmu_dir`)."""
    return fmu_dir


@pytest.fixture
def tmp_root(tmp_path, monkeypatch) -> Path:
    """The folder tempfile uses during the test; it must be empty again when the plant (or extraction) is gone."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root
