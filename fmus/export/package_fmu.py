"""Build an exported controller FMU: stage sources and description, compile, zip.

The staged ``sources/`` is complete (C files, FMI headers, ``build.sh``), so
the FMU can be rebuilt for another platform from its own archive; the binary
built here comes from the same command line (:func:`fmus.export.generate.compile_argv`).

Everything that can be refused is checked before the compiler starts: the
output file (:func:`check_output`: a ``.fmu`` in an existing folder where a
file can be created) and the size (:data:`MAX_PARAMS`).  The compiler runs in
a process group of its own with its temporaries under the export's temporary
folder, so an interrupt (``KeyboardInterrupt``; the CLI turns SIGTERM into
one during an export) kills the whole group and leaves no file behind.  The
FMU is then checked with ``fmpy.validation.validate_fmu`` and only a valid one
replaces ``out``.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

from fmus.build_fmus import SRC_DIR, find_compiler, fmi_headers, platform_dir, zip_into
from lbkan_fmu.errors import ConfigError, RunError

from . import generate
from .spec import ExportSpec

C_DIR = Path(__file__).parent / "c"
#: The largest θ̂ an export takes, per FMI version.  FMI 2.0 has no arrays: θ̂ and θ̂(0) are a scalar
#: variable per parameter (about 470 bytes of modelDescription each, read by every master at every load:
#: 150 000 parameters make 70 MB); FMI 3.0 keeps each in one array variable, and the bound is the
#: compile of θ̂(0) as C literals.
MAX_PARAMS = {"2.0": 150_000, "3.0": 1_000_000}


def kit_of(spec):
    """The module generating the FMU's parts from ``spec`` (``sources``, ``model_config_header``,
    ``build_script``, ``model_description``, ``compile_argv``): :mod:`fmus.export.generate` for a
    controller's :class:`ExportSpec`, :mod:`fmus.export.reference_fmu` for a loop's reference."""
    from . import reference_fmu

    return reference_fmu if isinstance(spec, reference_fmu.ReferenceSpec) else generate


def stage(spec: ExportSpec, root: Path) -> Path:
    """Lay out the unzipped FMU except the binary; returns the ``sources`` folder."""
    kit = kit_of(spec)
    src = root / "sources"
    for rel in kit.sources(spec):
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if rel == "common/model_config.h":
            dst.write_text(kit.model_config_header(spec), encoding="utf-8")
        else:
            shutil.copyfile(SRC_DIR / rel if rel.startswith("common/") else C_DIR / Path(rel).name, dst)
    include = src / "include"
    include.mkdir()
    for header in generate.FMI_HEADERS[spec.fmi_major]:
        shutil.copyfile(fmi_headers() / header, include / header)
    (src / "build.sh").write_text(kit.build_script(spec), encoding="utf-8")
    (root / "modelDescription.xml").write_text(kit.model_description(spec), encoding="utf-8")
    if spec.fmi_major == 3:
        (src / "buildDescription.xml").write_text(generate.build_description(spec), encoding="utf-8")
    return src


def compiler_argv(cc: str | None = None) -> list[str]:
    """The compiler command (:func:`fmus.build_fmus.find_compiler`); a missing compiler is a :class:`ConfigError`."""
    try:
        return find_compiler(cc)
    except FileNotFoundError as exc:
        raise ConfigError(f"cannot build the controller FMU: {exc}") from None


def compile_sources(spec: ExportSpec, src: Path, library: Path, compiler: list[str]) -> None:
    """Compile ``src`` (a staged ``sources/``) into ``library`` with ``compiler`` (:func:`compiler_argv`).

    The compiler runs in a new session (its own process group) with ``TMPDIR``
    inside the export's temporary folder: on any exception while it runs (an
    interrupt above all) the whole group is killed and waited for, so no
    ``cc1``/``as``/``ld`` outlives the export and no ``cc*`` temporary stays.
    """
    library.parent.mkdir(parents=True, exist_ok=True)
    argv = kit_of(spec).compile_argv(spec, compiler, "include", str(library.resolve()))
    scratch = src.parent.parent / "cc-tmp"       # inside the export's temporary folder
    scratch.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(scratch.resolve())}
    proc = subprocess.Popen(argv, cwd=src, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        _, stderr = proc.communicate()
    except BaseException:
        _kill_group(proc)
        raise
    if proc.returncode != 0:
        raise RunError(f"compiling {spec.name} failed (exit {proc.returncode}): {shlex.join(argv)}: "
                       f"{stderr.strip()}")


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL the compiler's process group (the driver and what it started) and reap the driver."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def check_output(out: Path, suffix: str = ".fmu") -> Path:
    """``out`` as an export can write it, checked before any work: a ``suffix`` (``.fmu``, or ``.ssp`` for a
    loop) name, not a folder, in an existing folder where a file can be created (a probe file is made and
    removed: ``/proc``, ``/sys``, read-only mounts and folders without write permission are refused here,
    not after compiling)."""
    out = Path(out)
    if out.suffix != suffix:
        raise ConfigError(f"{out}: the output file must end in {suffix}")
    if out.is_dir():
        raise ConfigError(f"{out}: is a folder, expected the {suffix} file to write")
    if not out.parent.is_dir():
        raise ConfigError(f"{out}: folder {out.parent} does not exist")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".probe", dir=out.parent)
    except OSError as exc:
        raise ConfigError(f"{out}: cannot write in folder {out.parent} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)
    if out.exists() and not os.access(out, os.W_OK):
        raise ConfigError(f"{out}: the file exists and is not writable")
    return out


def check_size(spec: ExportSpec) -> None:
    """Refuse a θ̂ larger than :data:`MAX_PARAMS` allows for the FMI version (one line, the remedy named)."""
    limit, p = MAX_PARAMS[spec.fmi_version], spec.network.num_params
    if p > limit:
        hint = ("; FMI 3.0 keeps θ̂ in one array variable and takes up to "
                f"{MAX_PARAMS['3.0']:,} (--fmi 3)" if spec.fmi_version == "2.0" else "")
        raise ConfigError(f"{spec.controller} has {p:,} parameters; an FMI {spec.fmi_version} export takes at most "
                          f"{limit:,}{hint}")


def problems_of(fmu: Path) -> list[str]:
    """What ``fmpy.validation.validate_fmu`` finds in ``fmu``, in seconds for any size.

    The same checks through fmpy's public functions: member paths,
    the XML schema, unique names, start values, causality / variability /
    initial, units and the model structure on every variable; the
    structured-name grammar once per name pattern (``theta[i]`` for every
    ``i``: the grammar's indices are any digits, so one stands for all).  fmpy
    runs an Earley parser per name, 5-13 ms each: 10 s for the 1 300 names of
    the paper's export, hours for 100 000 parameters.
    """
    import copy
    import re
    import zipfile

    from fmpy import read_model_description
    from fmpy.model_description import ValidationError
    from fmpy.validation import validate_model_description

    with zipfile.ZipFile(fmu) as zf:
        problems = [f'The file path "{f}" contains a backslash.' for f in zf.namelist() if "\\" in f]
    try:
        md = read_model_description(str(fmu), validate=True, validate_model_structure=True)
    except ValidationError as exc:
        return problems + list(exc.problems)
    except Exception as exc:        # not readable at all (as validate_fmu reports it)
        return problems + [str(exc)]
    patterns = {}
    for v in md.modelVariables:
        patterns.setdefault(re.sub(r"\[[0-9,]+\]", lambda m: "[" + ",".join("1" * (m[0].count(",") + 1)) + "]",
                                   v.name), v)
    names = copy.copy(md)
    names.modelVariables = list(patterns.values())
    return problems + validate_model_description(names, validate_variable_names=True)


def validate(fmu: Path, out: Path) -> None:
    """The built ``fmu`` checked as ``fmpy.validation.validate_fmu`` does (:func:`problems_of`); a problem is a
    :class:`RunError` (one line) and ``out`` is left as it was."""
    problems = problems_of(fmu)
    if problems:
        first = " ".join(str(problems[0]).split())
        raise RunError(f"the exported FMU is not valid ({len(problems)} problem(s) found by the checks of "
                       f"fmpy.validation.validate_fmu, the first: {first}); {out} was not written")


def export_fmu(spec: ExportSpec, out: Path, cc: str | None = None) -> Path:
    """Build the controller FMU ``out`` (a ``.fmu`` file, replaced atomically once valid) and return its path;
    ``spec`` may also be a loop's reference (:func:`kit_of`)."""
    import fmpy

    out = check_output(out)
    if kit_of(spec) is generate:
        check_size(spec)
    compiler = compiler_argv(cc)
    with tempfile.TemporaryDirectory(prefix=f"export-{spec.name}-") as tmp:
        root = Path(tmp) / spec.name
        src = stage(spec, root)
        library = root / "binaries" / platform_dir(spec.fmi_version) / f"{spec.name}{fmpy.sharedLibraryExtension}"
        compile_sources(spec, src, library, compiler)
        built = Path(tmp) / f"{spec.name}.fmu"
        zip_into(root, built)
        validate(built, out)
        partial = out.with_name(f".{out.name}.{os.getpid()}.part")
        try:
            shutil.copyfile(built, partial)
            os.replace(partial, out)
        finally:
            partial.unlink(missing_ok=True)
    return out
