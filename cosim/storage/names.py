"""The names of every results file, defined once, and the helpers every writer shares.

A **run folder** (``lbkan-fmu run``, or one run of a batch) holds
:data:`SUMMARY`, :data:`TIMESERIES`, :data:`SCENARIO`, :data:`SNAPSHOTS` and,
for an FMU plant run in a child process, :data:`FMU_LOG`.  A **batch folder**
(``compare`` / ``reproduce``) holds :data:`SUMMARY` (with a ``runs`` list),
:data:`SUMMARY_CSV`, :data:`SCENARIO`, the run folders :func:`run_dir` and, for
``reproduce``, :data:`TABLE_MD`, :data:`TABLE_CSV` and the :func:`init_file`
of each network.  ``explain`` adds :data:`EXPLAIN_JSON` and :data:`EXPLAIN_MD`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cosim.errors import ConfigError

SUMMARY = "summary.json"
TIMESERIES = "timeseries.npz"
SNAPSHOTS = "snapshots.npz"
SCENARIO = "scenario.toml"
FMU_LOG = "fmu.log"
SUMMARY_CSV = "summary.csv"
TABLE_MD, TABLE_CSV = "table1.md", "table1.csv"
EXPLAIN_JSON, EXPLAIN_MD = "explain.json", "explain.md"
#: A sweep's (and compare's) own files: what it is, the runs done so far, the tidy table; every writer's lock.
MANIFEST, JOURNAL, LOCK = "manifest.json", "runs.jsonl", ".lock"
RUNS_CSV, RUNS_PARQUET = "runs.csv", "runs.parquet"
#: The sub-folder of a batch holding its run folders.
RUNS = "runs"
#: Prefix of the temporary folder of a run in a child process (removed when it ends).
RUN_TMP_PREFIX = "lbkan-fmu-run-"


def run_dir(batch: Path, kind: str, seed) -> Path:
    """The run folder ``runs/<controller>/seed<N>/`` of a batch."""
    return Path(batch) / RUNS / str(kind) / f"seed{seed}"


def init_file(folder: Path, kind: str) -> Path:
    """The initialisation file ``init-<network>.npz`` ``reproduce`` writes for ``kind``."""
    return Path(folder) / f"init-{kind}.npz"


def make_dir(folder: Path) -> Path:
    """Create ``folder`` (and its parents); a ConfigError naming it when that fails."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(f"{folder}: exists and is not a folder (expected an output folder)") from None
    except OSError as exc:
        raise ConfigError(f"{folder}: cannot create output folder ({exc.strerror})") from None
    return folder


def check_out_dir(folder: Path) -> Path:
    """``folder`` for results, checked before any work: a ConfigError naming it when it is an
    existing file or cannot be created or written."""
    folder = make_dir(folder)
    probe = folder / ".lbkan-fmu-write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"{folder}: cannot write in the output folder ({exc.strerror})") from None
    return folder


def check_out_file(path: Path) -> Path:
    """``path`` for a results file, checked before any work: not a folder, its folder creatable."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder (expected a file to write)")
    make_dir(path.parent)
    return path


def jsonable(obj):
    """``obj`` ready for ``json.dumps``: NaN and infinities as null (they are not JSON), tuples
    as lists, NumPy scalars as Python numbers."""
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def number(value, spec: str = ".4f") -> str:
    """``value`` formatted with ``spec``; ``"n/a"`` for an undefined one (None, NaN: a metric
    over an empty window, an estimate the controller does not make)."""
    if value is None or (isinstance(value, (float, np.floating)) and not np.isfinite(value)):
        return "n/a"
    return format(value, spec)


def plus_minus(mean, std, spec: str = ".4f", std_spec: str | None = None) -> str:
    """``"mean ± std"``; ``"n/a"`` for an undefined mean, the mean alone for an undefined std (one run)."""
    if number(mean) == "n/a":
        return "n/a"
    s = number(std, std_spec or spec)
    return number(mean, spec) if s == "n/a" else f"{number(mean, spec)} ± {s}"


def write_json(path: Path, doc: dict, ensure_ascii: bool = True) -> Path:
    """``doc`` (made :func:`jsonable`) as indented JSON with a final newline."""
    path = Path(path)
    path.write_text(json.dumps(jsonable(doc), indent=2, ensure_ascii=ensure_ascii) + "\n", encoding="utf-8")
    return path
