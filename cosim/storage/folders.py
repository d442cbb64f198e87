"""Which results an output folder holds, who may write into it, and the lock every writer takes.

The rule (issue 29): a folder holding results of another kind (a ``run``'s
files, a sweep, a ``compare`` or ``reproduce`` batch) or of another scenario
is refused unless ``--force``, which removes those results first.  A repeat
of the same ``run`` — the same resolved ``scenario.toml``, seed included —
replaces the folder and says so; ``sweep`` and ``compare`` continue their own
folder with ``--resume`` (:func:`check_folder`).  Other files (a user's, an
``init-*.npz`` a run reads) never count and are never removed.

Every writer (``run``, ``compare``, ``sweep``, ``reproduce``) holds
:class:`Lock` while it writes, so a second one into the same folder is
refused whatever its kind; a killed holder never leaves a stale lock.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path

from cosim.errors import ConfigError, RunError
from cosim.storage.names import (EXPLAIN_JSON, EXPLAIN_MD, FMU_LOG, JOURNAL, LOCK, MANIFEST, RUNS, RUNS_CSV,
                                 RUNS_PARQUET, SCENARIO, SNAPSHOTS, SUMMARY, SUMMARY_CSV, TABLE_CSV, TABLE_MD,
                                 TIMESERIES)

#: The files of every kind of results (removed by ``--force``), beside the folder :data:`RUNS`.
RESULT_FILES = (SUMMARY, TIMESERIES, SNAPSHOTS, SCENARIO, FMU_LOG, SUMMARY_CSV, TABLE_MD, TABLE_CSV, EXPLAIN_JSON,
                EXPLAIN_MD, MANIFEST, JOURNAL, RUNS_CSV, RUNS_PARQUET)
#: What each kind is called in a message.
KIND_NAMES = {"run": "a run's results", "sweep": "a sweep", "compare": "a compare batch",
              "reproduce": "a reproduce batch"}


def folder_kind(folder: Path) -> str | None:
    """``"reproduce"``, ``"compare"``, ``"sweep"``, ``"run"`` or None (no results) for what ``folder`` holds."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    if (folder / TABLE_MD).is_file() or (folder / TABLE_CSV).is_file():
        return "reproduce"
    if any((folder / n).exists() for n in (MANIFEST, JOURNAL, RUNS, RUNS_CSV)):
        return "compare" if "controllers" in _summary(folder) else "sweep"
    if any((folder / n).is_file() for n in (SUMMARY, TIMESERIES, SNAPSHOTS, SCENARIO)):
        return "run"
    return None


def _summary(folder: Path) -> dict:
    try:
        doc = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def clear_results(folder: Path) -> None:
    """Remove the results of any kind from ``folder`` (``--force``); other files stay."""
    folder = Path(folder)
    shutil.rmtree(folder / RUNS, ignore_errors=True)
    for name in RESULT_FILES:
        try:
            (folder / name).unlink(missing_ok=True)
        except IsADirectoryError:
            shutil.rmtree(folder / name, ignore_errors=True)
        except OSError as exc:
            raise ConfigError(f"{folder / name}: cannot remove it (--force) ({exc.strerror})") from None


def claim_folder(folder: Path, what: str, force: bool) -> None:
    """Refuse ``what`` (``"reproduce"``) in a folder holding results of any kind, unless ``force`` (removes them)."""
    kind = folder_kind(folder)
    if kind is None:
        return
    if not force:
        raise ConfigError(f"{folder}: holds {KIND_NAMES[kind]}; {what} is refused there (use another --out, "
                          f"or --force to replace it)")
    clear_results(folder)


def claim_run_folder(folder: Path, scenario_text: str, force: bool) -> str:
    """May ``run`` write into ``folder``?  ``""``, or a note when it replaces the same run; a ConfigError when refused.

    ``scenario_text``: the run's resolved ``scenario.toml`` (seed included).
    The folder's earlier results are removed when it may be written
    (a repeat, or ``force``), so that nothing of them stays beside the new
    ones (an ``fmu.log``, an ``explain.md``).
    """
    folder = Path(folder)
    kind = folder_kind(folder)
    if kind is None:
        return ""
    note = ""
    if not force:
        if kind != "run":
            raise ConfigError(f"{folder}: holds {KIND_NAMES[kind]}; a run is refused there (use another --out, "
                              f"or --force to replace it)")
        try:
            same = (folder / SCENARIO).read_text(encoding="utf-8") == scenario_text
        except (OSError, UnicodeDecodeError):
            same = False
        if not same:
            raise ConfigError(f"{folder}: holds another run (a different scenario or seed); use another --out, "
                              f"or --force to replace it")
        note = f"{folder}: replacing the earlier run of the same scenario and seed"
    clear_results(folder)
    return note


def check_folder(folder: Path, digest: str, resume: bool, force: bool) -> bool:
    """May a sweep (or ``compare``) write into ``folder``?  True when it continues an earlier one (``--resume``).

    A folder holding a sweep or a batch is refused unless ``resume`` (same
    sweep only) or ``force`` (start over: every earlier result removed); one
    holding a ``run``'s results is refused unless ``force``.
    """
    folder = Path(folder)
    kind = folder_kind(folder)
    if kind is None:
        return False
    if force:
        clear_results(folder)
        return False
    if kind == "run":
        raise ConfigError(f"{folder}: holds a run's results ({TIMESERIES}, {SUMMARY}); a batch is refused there "
                          f"(use another --out, or --force to replace them)")
    if not resume:
        raise ConfigError(f"{folder}: holds an earlier sweep or batch; use --resume to continue it "
                          f"or --force to start over")
    try:
        old = json.loads((folder / MANIFEST).read_text(encoding="utf-8")).get("hash")
    except (OSError, ValueError, AttributeError):
        old = None
    if old != digest:
        raise ConfigError(f"{folder}: holds another sweep (a different scenario or axes); "
                          f"--resume continues only the same sweep, --force starts over")
    return True


def check_resume(folder: Path, controllers: list, seeds: list) -> None:
    """A ConfigError when ``--resume`` would change the batch in ``folder``: other controllers or seeds.

    ``seeds``: ``[first, last + 1]`` as the manifest records them.  A folder
    without a manifest has nothing to continue (:func:`check_folder` says so).
    """
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(doc, dict):
        return
    old = doc.get("controllers")
    if isinstance(old, list) and old != list(controllers):
        raise ConfigError(f"{folder}: the batch there ran --controllers {','.join(map(str, old))}; --resume continues "
                          f"only the same batch (not {','.join(controllers)}): use --controllers "
                          f"{','.join(map(str, old))}, or --force to start over")
    old = doc.get("seeds")
    if isinstance(old, list) and len(old) == 2 and old != list(seeds):
        raise ConfigError(f"{folder}: the batch there ran seeds {old[0]}..{old[1] - 1}; --resume continues only the "
                          f"same batch (not seeds {seeds[0]}..{seeds[1] - 1}): use --seed {old[0]} --runs "
                          f"{old[1] - old[0]}, or --force to start over")


@contextlib.contextmanager
def writing_run(out: Path, scenario, seed: int, force: bool, warn):
    """Around ``run`` writing into ``out``: its lock, the folder rule (:func:`claim_run_folder`; ``warn(note)``
    says a repeat replaces the folder) and, when the results cannot be written (a RunError: disk full),
    a ``summary.json`` saying why (:func:`cosim.storage.run_folder.write_failure`)."""
    from cosim.config.scenario import dumps
    from cosim.storage.run_folder import write_failure

    with Lock(out, "run"):
        note = claim_run_folder(out, dumps(scenario), force)
        if note:
            warn(note)
        try:
            yield
        except RunError as exc:
            if write_failure(out, scenario, seed, str(exc)):
                raise RunError(f"{exc}; {Path(out) / SUMMARY} says so") from None
            raise


#: The folders this process holds the lock of, and how many times (a reproduce holds it over its compare).
_HELD: dict[str, list] = {}


class Lock:
    """An exclusive ``flock`` on ``DIR/.lock`` while ``what`` (``"run"``, ``"sweep"``, ...) writes into DIR.

    Released by the kernel when the holder dies.  Taken again by the same
    process (``reproduce`` → ``compare`` → the sweep), it is the same lock.
    """

    def __init__(self, folder: Path, what: str = "sweep"):
        self.path = Path(folder) / LOCK
        self.what = what
        self.key = os.path.realpath(folder)

    def __enter__(self):
        import fcntl

        held = _HELD.get(self.key)
        if held is not None:
            held[1] += 1
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").split()
            os.close(fd)
            pid = holder[0] if holder else "?"
            what = holder[1] if len(holder) > 1 else "sweep"     # a lock written before the kind was
            raise ConfigError(f"{self.path.parent}: another {what} (pid {pid}) is writing into this folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {self.what}".encode(), 0)
        _HELD[self.key] = [fd, 1]
        return self

    def __exit__(self, *exc):
        held = _HELD[self.key]
        held[1] -= 1
        if held[1] == 0:
            del _HELD[self.key]
            os.close(held[0])        # closing releases the lock; the file stays (another may hold it now)
