"""Safe extraction of FMU archives (bad input: an entry that would extract outside its folder).

An FMU is a zip file from an arbitrary tool, so it is treated as untrusted
input: every member is checked *before* anything is written, and the target
is always a fresh temporary folder that is removed again if extraction fails.

Refused, each with a one-line :class:`~lbkan_fmu.errors.ConfigError` naming
the file and the member:

* a member with an absolute path, a drive letter (``C:...``) or a ``..``
  component, or whose resolved path leaves the target folder (backslashes
  count as separators, as a Windows tool would read them);
* a symbolic link member (it could point anywhere once extracted);
* more members than :attr:`ArchiveLimits.max_members` (duplicates counted), or a declared total
  uncompressed size above :attr:`ArchiveLimits.max_total_bytes` (zip bombs).
  Sizes are checked against the declared sizes first and then counted again
  while copying, so a member that lies about its size cannot exceed the cap.

A name that occurs more than once (some tools write a member twice; ``zipfile``
allows it, ``unzip -o`` and fmpy accept it) is extracted once, from its *last*
entry, as ``unzip -o`` and :meth:`zipfile.ZipFile.extractall` leave it.  Every
entry is still checked against the rules above, and the size caps count all of
them.
"""

from __future__ import annotations

import posixpath
import re
import shutil
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from lbkan_fmu.errors import ConfigError

_DRIVE = re.compile(r"^[A-Za-z]:")
_CHUNK = 1 << 20


@dataclass(frozen=True)
class ArchiveLimits:
    """Caps on what an FMU archive may contain.

    Parameters
    ----------
    max_total_bytes : int
        Largest total uncompressed size of all members (default 1 GiB).
    max_members : int
        Largest number of members, directories included (default 10 000).
    """

    max_total_bytes: int = 1 << 30
    max_members: int = 10_000

    def __post_init__(self):
        for name in ("max_total_bytes", "max_members"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"ArchiveLimits.{name} must be a positive int, got {value!r}")


def _open(path: Path) -> zipfile.ZipFile:
    if not path.exists():
        raise ConfigError(f"FMU file {path} does not exist")
    if not path.is_file():
        raise ConfigError(f"FMU file {path} is not a file")
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ConfigError(f"FMU file {path} is not a zip archive ({exc})") from None


def _unsafe_reason(name: str) -> str | None:
    """Why the member ``name`` must not be extracted, or None if it is safe."""
    if "\x00" in name:
        return "has a NUL character in its name"
    unified = name.replace("\\", "/")
    if unified.startswith("/"):
        return "has an absolute path"
    if _DRIVE.match(unified):
        return "has a drive letter"
    if ".." in unified.split("/"):
        return "has a '..' component"
    normal = posixpath.normpath(unified)
    if normal.startswith("../") or normal == ".." or posixpath.isabs(normal):
        return "would extract outside its folder"
    return None


def _is_symlink(info: zipfile.ZipInfo) -> bool:
    # Unix mode bits live in the high 16 bits of external_attr (create_system 3).
    return stat.S_ISLNK(info.external_attr >> 16)


def check_archive(path: Path | str, limits: ArchiveLimits = ArchiveLimits()) -> list[zipfile.ZipInfo]:
    """Check that the archive at ``path`` is safe to extract; return its members.

    Raises
    ------
    ConfigError
        The file does not exist, is not a zip, or a member or the archive as
        a whole breaks one of the rules in the module docstring.
    """
    path = Path(path)
    with _open(path) as zf:
        infos = zf.infolist()
    if len(infos) > limits.max_members:
        raise ConfigError(f"FMU archive {path} has {len(infos)} members, more than the limit of "
                          f"{limits.max_members}")
    total = 0
    for info in infos:
        reason = _unsafe_reason(info.filename)
        if reason is None and _is_symlink(info):
            reason = "is a symbolic link"
        if reason is not None:
            raise ConfigError(f"FMU archive {path}: member {info.filename!r} {reason}; refusing to extract")
        total += info.file_size
    if total > limits.max_total_bytes:
        raise ConfigError(f"FMU archive {path} would extract to {total} bytes, more than the limit of "
                          f"{limits.max_total_bytes}")
    return infos


def _last_of_each_name(infos: list[zipfile.ZipInfo]) -> list[tuple[str, zipfile.ZipInfo]]:
    """``(normalised name, member)`` once per name, the last entry of a name winning (as ``unzip -o``).

    The output keeps the archive order of each name's first entry, so a folder
    still comes before the files in it.
    """
    last: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        last[posixpath.normpath(info.filename.replace("\\", "/"))] = info
    return list(last.items())


def _extract_into(path: Path, zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo], root: Path,
                  limits: ArchiveLimits) -> None:
    resolved_root = root.resolve()
    budget = limits.max_total_bytes
    # Each target is written once ("xb" still refuses anything already there).
    for rel, info in _last_of_each_name(infos):
        target = (root / rel).resolve()
        # The string checks above should make this impossible; resolve() is
        # the last word (it also sees through anything already on disk).
        if target != resolved_root and resolved_root not in target.parents:
            raise ConfigError(f"FMU archive {path}: member {info.filename!r} would extract outside its folder")
        if info.is_dir() or rel == ".":
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as src, open(target, "xb") as dst:
            while chunk := src.read(_CHUNK):
                budget -= len(chunk)
                if budget < 0:
                    raise ConfigError(f"FMU archive {path}: member {info.filename!r} decompresses beyond the "
                                      f"limit of {limits.max_total_bytes} bytes")
                dst.write(chunk)


def extract_fmu(path: Path | str, limits: ArchiveLimits = ArchiveLimits(), prefix: str = "lbkan-fmu-") -> Path:
    """Extract the FMU at ``path`` into a new temporary folder and return it.

    The folder is created with :func:`tempfile.mkdtemp` (so it honours
    ``tempfile.tempdir`` / ``$TMPDIR``); the caller owns it and must remove it
    (``shutil.rmtree``).  Every member is checked before anything is written;
    if extraction fails half-way the folder is removed before the error is
    raised.

    Raises
    ------
    ConfigError
        As :func:`check_archive`, or a member could not be extracted (corrupt
        data, CRC mismatch, encrypted member, disk full).
    """
    path = Path(path)
    infos = check_archive(path, limits)
    root = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        with _open(path) as zf:
            _extract_into(path, zf, infos, root, limits)
    except ConfigError:
        shutil.rmtree(root, ignore_errors=True)
        raise
    except Exception as exc:    # BadZipFile, zlib.error, CRC mismatch, encrypted member, disk full, ...
        shutil.rmtree(root, ignore_errors=True)
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"FMU archive {path}: extraction failed ({detail})") from None
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    return root
