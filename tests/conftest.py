"""Shared fixtures: the project's FMUs, built once per test session into a temporary folder."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from fmus import build_all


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
