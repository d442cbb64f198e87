"""Compile the project's FMUs from the C sources in ``fmus/src`` and zip them.

Usage from Python::

    from fmus import build_fmu, build_all
    path = build_fmu("four_state_fmi2", Path("/tmp/fmus"))

or from a shell: ``python -m fmus OUT_DIR [NAME ...] [--cc CC] [--force]``.

Each build happens in a fresh temporary folder (nothing is ever written next
to the sources, so it works from a read-only site-packages), and the finished
``.fmu`` is moved into ``out_dir`` atomically, so concurrent builders never
see a half-written archive.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from . import write_description as description
from .models import MODELS, ModelSpec

SRC_DIR = Path(__file__).parent / "src"
FMU_NAMES: tuple[str, ...] = tuple(MODELS)

# -ffp-contract=off: never fuse a*b+c into an FMA (clang's default, gcc's on
# aarch64 outside ISO mode), so the binary rounds exactly like the Python and
# numba reference implementations of the same formulas.
# -fvisibility=hidden: export only the FMI API, never the shared core.
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden")
LIBS = ("-lm",)


def find_compiler(cc: str | None = None) -> list[str]:
    """The compiler command: ``cc``, else ``$CC``, else ``cc``/``gcc``/``clang`` on PATH."""
    chosen = cc or os.environ.get("CC")
    if chosen:
        argv = shlex.split(chosen)   # $CC may carry a wrapper or flags, e.g. "ccache gcc"
        if not argv or shutil.which(argv[0]) is None:
            raise FileNotFoundError(f"C compiler {chosen!r} not found on PATH")
        return argv
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    raise FileNotFoundError("no C compiler found: install gcc (or clang) or set $CC")


def fmi_headers() -> Path:
    """The FMI 2.0 / 3.0 headers that ship with the installed fmpy."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    for header in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (folder / header).is_file():
            raise FileNotFoundError(f"FMI header {header} not found in {folder} (is fmpy installed?)")
    return folder


def platform_dir(fmi_version: str) -> str:
    """binaries/<platform> as the running fmpy will look for it (works on aarch64 too)."""
    import fmpy

    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


def _inputs(spec: ModelSpec) -> list[Path]:
    here = Path(__file__).parent
    return [SRC_DIR / f for f in spec.sources()] + [here / "build_fmus.py", here / "models.py",
                                                    here / "write_description.py"]


def _up_to_date(fmu: Path, spec: ModelSpec) -> bool:
    if not fmu.is_file():
        return False
    built = fmu.stat().st_mtime
    return all(p.stat().st_mtime < built for p in _inputs(spec))


def _spec(name: str) -> ModelSpec:
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown FMU {name!r}; known: {', '.join(FMU_NAMES)}") from None


def _stage(spec: ModelSpec, root: Path) -> Path:
    """Lay out the unzipped FMU except the binary; returns the sources folder."""
    sources = root / "sources"
    for rel in spec.sources():
        dst = sources / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(SRC_DIR / rel, dst)
    (sources / "common" / "model_config.h").write_text(description.model_config_header(spec))
    (root / "modelDescription.xml").write_text(description.model_description(spec), encoding="utf-8")
    if spec.fmi_version != "2.0":
        (sources / "buildDescription.xml").write_text(description.build_description(spec), encoding="utf-8")
    return sources


def _compile(spec: ModelSpec, sources: Path, library: Path, cc: str | None) -> None:
    library.parent.mkdir(parents=True)
    c_files = [str(sources / f) for f in spec.sources() if f.endswith(".c")]
    argv = [*find_compiler(cc), *CFLAGS, "-I", str(fmi_headers()), *c_files, "-o", str(library), *LIBS]
    proc = subprocess.run(argv, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling {spec.name} failed (exit {proc.returncode}): {shlex.join(argv)}\n"
                           f"{proc.stderr.strip()}")


def zip_into(root: Path, target: Path) -> None:
    """Zip the tree ``root`` as ``target`` atomically: written beside it, then renamed (one file system)."""
    partial = target.with_name(f".{target.name}.{os.getpid()}.part")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(p for p in root.rglob("*") if p.is_file()):
                zf.write(path, path.relative_to(root).as_posix())
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)


def build_fmu(name: str, out_dir: Path, cc: str | None = None, *, force: bool = False) -> Path:
    """Build ``<out_dir>/<name>.fmu`` and return its path.

    Skipped when that file already exists and is newer than every source it is
    made from (pass ``force=True`` to rebuild anyway, e.g. with another compiler).
    """
    import fmpy

    spec = _spec(name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{name}.fmu"
    if not force and _up_to_date(fmu, spec):
        return fmu
    with tempfile.TemporaryDirectory(prefix=f"fmus-{name}-") as tmp:
        root = Path(tmp) / name
        sources = _stage(spec, root)
        library = root / "binaries" / platform_dir(spec.fmi_version) / f"{name}{fmpy.sharedLibraryExtension}"
        _compile(spec, sources, library, cc)
        zip_into(root, fmu)
    return fmu


def build_all(out_dir: Path, cc: str | None = None, *, force: bool = False) -> dict[str, Path]:
    """Build every FMU in :data:`FMU_NAMES`; returns ``{name: path}``."""
    return {name: build_fmu(name, out_dir, cc, force=force) for name in FMU_NAMES}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmus", description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"FMUs to build (default: all of {', '.join(FMU_NAMES)})")
    parser.add_argument("--cc", help="C compiler (default: $CC, else cc/gcc/clang)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.names) - set(FMU_NAMES))
    if unknown:
        parser.error(f"unknown FMU(s) {', '.join(unknown)}; known: {', '.join(FMU_NAMES)}")
    for name in args.names or FMU_NAMES:
        print(build_fmu(name, args.out_dir, args.cc, force=args.force))
    return 0
