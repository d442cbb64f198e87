"""The Reference FMU StateSpace rebuilt with its setUInt64 and x0 defects fixed, for the tests.

The build is :func:`fmus.statespace_fixed.build_fixed_statespace` (its docstring names the two
defects); here it is taken from the shared Reference FMUs (:func:`tests.fmu_access.reference_fmus`)
and skips the calling test where it cannot be made.  Used by tests/test_defects_fmu_structural.py
and tests/test_rivals_sampled.py.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fmus.statespace_fixed import CAN_REBUILD, build_fixed_statespace
from tests.fmu_access import reference_fmus

REFERENCE = reference_fmus("fmi3/StateSpace.fmu")
STATESPACE = (REFERENCE.folder or Path("/nonexistent")) / "fmi3" / "StateSpace.fmu"
needs_rebuild = pytest.mark.skipif(not CAN_REBUILD, reason="rebuilds the x86_64-linux binary of StateSpace.fmu")


def fixed_statespace(folder: Path) -> Path:
    """The FMU folder (under ``folder``) holding the fixed ``fmi3/StateSpace.fmu``; skips without a C compiler."""
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler to rebuild StateSpace.fmu")
    return build_fixed_statespace(STATESPACE, folder / "fmus")
