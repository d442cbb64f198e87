"""Build an exported controller FMU: stage sources and description, compile, zip.

The staged ``sources/`` is complete (C files, FMI headers, ``build.sh``), so
the FMU can be rebuilt for another platform from its own archive; the binary
built here comes from the same command line (:func:`fmus.export.generate.compile_argv`).
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

from fmus.build import SRC_DIR, find_compiler, fmi_headers, platform_dir, zip_into
from lbkan_fmu.errors import ConfigError, RunError

from . import generate
from .spec import ExportSpec

C_DIR = Path(__file__).parent / "c"


def stage(spec: ExportSpec, root: Path) -> Path:
    """Lay out the unzipped FMU except the binary; returns the ``sources`` folder."""
    src = root / "sources"
    for rel in generate.sources(spec):
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if rel == "common/model_config.h":
            dst.write_text(generate.model_config_header(spec), encoding="utf-8")
        else:
            shutil.copyfile(SRC_DIR / rel if rel.startswith("common/") else C_DIR / Path(rel).name, dst)
    include = src / "include"
    include.mkdir()
    for header in generate.FMI_HEADERS[spec.fmi_major]:
        shutil.copyfile(fmi_headers() / header, include / header)
    (src / "build.sh").write_text(generate.build_script(spec), encoding="utf-8")
    (root / "modelDescription.xml").write_text(generate.model_description(spec), encoding="utf-8")
    if spec.fmi_major == 3:
        (src / "buildDescription.xml").write_text(generate.build_description(spec), encoding="utf-8")
    return src


def compile_sources(spec: ExportSpec, src: Path, library: Path, cc: str | None = None) -> None:
    """Compile ``src`` (a staged ``sources/``) into ``library``; a missing compiler is a :class:`ConfigError`."""
    try:
        compiler = find_compiler(cc)
    except FileNotFoundError as exc:
        raise ConfigError(f"cannot build the controller FMU: {exc}") from None
    library.parent.mkdir(parents=True, exist_ok=True)
    argv = generate.compile_argv(spec, compiler, "include", str(library.resolve()))
    proc = subprocess.run(argv, cwd=src, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RunError(f"compiling {spec.name} failed (exit {proc.returncode}): {shlex.join(argv)}: "
                       f"{proc.stderr.strip()}")


def export_fmu(spec: ExportSpec, out: Path, cc: str | None = None) -> Path:
    """Build the controller FMU ``out`` (a ``.fmu`` file, replaced atomically) and return its path."""
    import fmpy

    out = Path(out)
    if out.suffix != ".fmu":
        raise ConfigError(f"{out}: the output file must end in .fmu")
    if not out.parent.is_dir():
        raise ConfigError(f"{out}: folder {out.parent} does not exist")
    with tempfile.TemporaryDirectory(prefix=f"export-{spec.name}-") as tmp:
        root = Path(tmp) / spec.name
        src = stage(spec, root)
        library = root / "binaries" / platform_dir(spec.fmi_version) / f"{spec.name}{fmpy.sharedLibraryExtension}"
        compile_sources(spec, src, library, cc)
        zip_into(root, out)
    return out
