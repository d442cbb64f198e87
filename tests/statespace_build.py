"""The Reference FMU StateSpace (FMI 3.0) rebuilt from its own sources with two of its defects fixed.

The shared StateSpace.fmu (a development build of the Modelica Reference FMUs) has two defects that
stop what the tests need of it:

- its ``setUInt64`` checks ``nValues`` after advancing its index, so it refuses every structural
  value (``m``, ``n``, ``r``: "Expected nValues >= 2 but was 1"); fixed by checking before the read;
- its ``setStartValues`` sets ``x = x0`` and then ``x = 0``, and nothing copies the parameter ``x0``
  into ``x`` later, so ``x(0)`` is always 0 whatever ``x0``; the linear designs' finite-difference
  model (:func:`lbkan_fmu.linear.linearize.linearize_discrete_fd`) resets the plant to ``x_op ± e``
  through ``[plant] x0_parameters = ["x0"]`` and needs it honoured; fixed by setting ``x`` where
  ``x0`` is set (``setFloat64``, before initialisation: the meaning of an "Initial state vector").

:func:`fixed_statespace` unpacks the FMU, patches ``sources/model.c`` (asserting each patch applied),
compiles it with gcc against fmpy's FMI 3.0 headers and zips the FMU again with the new x86_64-linux
binary.  Used by tests/test_defects_fmu_structural.py and tests/test_rivals_sampled.py.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.fmu_access import reference_fmus

REFERENCE = reference_fmus("fmi3/StateSpace.fmu")
STATESPACE = (REFERENCE.folder or Path("/nonexistent")) / "fmi3" / "StateSpace.fmu"
# the binary rebuilt is the x86_64-linux one (the other platforms' stay as shipped)
CAN_REBUILD = sys.platform == "linux" and os.uname().machine == "x86_64"
needs_rebuild = pytest.mark.skipif(not CAN_REBUILD, reason="rebuilds the x86_64-linux binary of StateSpace.fmu")


def _patch(text: str, start_marker: str, old: str, new: str, drop: str = "") -> str:
    """``text`` with ``old`` → ``new`` (and ``drop`` removed) inside the function starting at ``start_marker``."""
    start = text.index(start_marker)
    end = text.index("\n}\n", start)
    body = text[start:end]
    fixed = body.replace(old, new)
    if drop:
        fixed = fixed.replace(drop, "")
    assert fixed != body, f"StateSpace model.c: the patch of {start_marker!r} did not apply"
    return text[:start] + fixed + text[end:]


def fixed_statespace(folder: Path, source: Path = STATESPACE) -> Path:
    """Build the fixed StateSpace into ``folder``; returns the FMU folder holding ``fmi3/StateSpace.fmu``.

    Skips the calling test when no C compiler is found.
    """
    import fmpy

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler to rebuild StateSpace.fmu")
    src = folder / "src"
    with zipfile.ZipFile(source) as zf:
        zf.extractall(src)
        infos = zf.infolist()
    model = src / "sources" / "model.c"
    text = model.read_text()
    text = _patch(text, "Status setUInt64(", "    const uint64_t v = values[(*index)++];",
                  "    ASSERT_NVALUES(1);\n    const uint64_t v = values[(*index)++];",
                  drop="            ASSERT_NVALUES(1);\n")
    text = _patch(text, "Status setFloat64(", "            M(x0)[i] = values[(*index)++];\n",
                  "            M(x0)[i] = values[(*index)++];\n            M(x)[i] = M(x0)[i];\n")
    model.write_text(text)
    so = folder / "StateSpace.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-std=gnu99", "-DFMI_VERSION=3", "-DDISABLE_PREFIX",
                    "-I", str(src / "sources"), "-I", str(headers),
                    *(str(src / "sources" / f) for f in ("fmi3Functions.c", "model.c", "cosimulation.c")),
                    "-o", str(so), "-lm"], check=True, capture_output=True)
    dst = folder / "fmus" / "fmi3" / "StateSpace.fmu"
    dst.parent.mkdir(parents=True)
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in infos:
            data = so.read_bytes() if info.filename.endswith("x86_64-linux/StateSpace.so") else zin.read(info)
            zout.writestr(info, data)
    return dst.parent.parent
