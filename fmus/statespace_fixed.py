"""The Modelica Reference FMU StateSpace (FMI 3.0) rebuilt from its own sources with two defects fixed.

The StateSpace.fmu of the shared Reference FMUs (a development build) has two defects that stop a
closed loop the linear rivals can be designed on:

- its ``setUInt64`` checks ``nValues`` after advancing its index, so it refuses every structural
  value (``m``, ``n``, ``r``: "Expected nValues >= 2 but was 1"); fixed by checking before the read;
- its ``setStartValues`` sets ``x = x0`` and then ``x = 0``, and nothing copies the parameter ``x0``
  into ``x`` later, so ``x(0)`` is always 0 whatever ``x0``.  The linear designs' finite-difference
  model (:func:`lbkan_fmu.linear.linearize.linearize_discrete_fd`) resets the plant to ``x_op ± e``
  through ``[plant] x0_parameters = ["x0"]`` and needs it honoured; fixed by setting ``x`` where
  ``x0`` is set (``setFloat64``: the meaning of an "Initial state vector").

:func:`build_fixed_statespace` unpacks the FMU, patches ``sources/model.c`` (refusing to go on if a
patch does not apply), compiles it with the system C compiler against fmpy's FMI 3.0 headers and
zips the FMU again with the new x86_64-linux binary.  The command line::

    python -m fmus.statespace_fixed SOURCE.fmu OUT_DIR      # writes OUT_DIR/fmi3/StateSpace.fmu

so that ``--fmu-dir OUT_DIR`` runs ``scenarios/statespace.toml``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

#: The binary rebuilt (the other platforms' stay as shipped).
BINARY = "x86_64-linux/StateSpace.so"
CAN_REBUILD = sys.platform == "linux" and os.uname().machine == "x86_64"


def _patch(text: str, start_marker: str, old: str, new: str, drop: str = "") -> str:
    """``text`` with ``old`` → ``new`` (and ``drop`` removed) inside the C function starting at ``start_marker``."""
    start = text.index(start_marker)
    end = text.index("\n}\n", start)
    body = text[start:end]
    fixed = body.replace(old, new)
    if drop:
        fixed = fixed.replace(drop, "")
    if fixed == body:
        raise RuntimeError(f"StateSpace model.c: the fix of {start_marker!r} did not apply (other sources?)")
    return text[:start] + fixed + text[end:]


def build_fixed_statespace(source: Path, out: Path) -> Path:
    """Write the fixed ``out/fmi3/StateSpace.fmu`` from ``source`` (the shipped FMU); returns ``out``.

    Raises
    ------
    RuntimeError
        Not on x86_64 Linux, no C compiler (``gcc`` or ``cc``), or the sources are not the ones fixed.
    """
    import fmpy

    if not CAN_REBUILD:
        raise RuntimeError("rebuilding StateSpace.fmu needs x86_64 Linux (its x86_64-linux binary is replaced)")
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise RuntimeError("rebuilding StateSpace.fmu needs a C compiler (gcc or cc) on PATH")
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="statespace_") as tmp:
        src = Path(tmp) / "src"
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
        so = Path(tmp) / "StateSpace.so"
        headers = Path(fmpy.__file__).parent / "c-code"
        subprocess.run([cc, "-shared", "-fPIC", "-O1", "-std=gnu99", "-DFMI_VERSION=3", "-DDISABLE_PREFIX",
                        "-I", str(src / "sources"), "-I", str(headers),
                        *(str(src / "sources" / f) for f in ("fmi3Functions.c", "model.c", "cosimulation.c")),
                        "-o", str(so), "-lm"], check=True, capture_output=True)
        dst = out / "fmi3" / "StateSpace.fmu"
        dst.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(source) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in infos:
                data = so.read_bytes() if info.filename.endswith(BINARY) else zin.read(info)
                zout.writestr(info, data)
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m fmus.statespace_fixed SOURCE.fmu OUT_DIR", file=sys.stderr)
        return 2
    try:
        out = build_fixed_statespace(Path(args[0]), Path(args[1]))
    except (RuntimeError, OSError, subprocess.CalledProcessError) as exc:
        print(f"fmus.statespace_fixed: {exc}", file=sys.stderr)
        return 1
    print(out / "fmi3" / "StateSpace.fmu")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
