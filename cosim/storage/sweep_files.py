"""A sweep's folder: its manifest, the journal of finished runs, the lock, and the tidy tables.

``manifest.json`` says what the sweep is (the scenario's hash, the axes, the
run ids, the versions); ``runs.jsonl`` gets one line per finished run as it
finishes (the source of ``--resume``: a line cut short by a kill is ignored);
``.lock`` is held (``flock``, :class:`cosim.storage.folders.Lock`) while a sweep
writes, so a second writer into the same folder is refused and a killed one
never leaves a stale lock.
``runs.csv`` (and ``runs.parquet`` with pyarrow) has one row per run,
``summary.csv`` one per group of runs with the same controller and axis
values.  Floats are written with ``repr``, so they read back bit for bit.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import statistics
from pathlib import Path

from cosim.config import scenario as sc
from cosim.storage.batch import STEP_METRICS
from cosim.errors import ConfigError
from cosim.storage.folders import Lock, check_folder  # noqa: F401  (the sweep's folder rule and lock)
from cosim.storage.names import (JOURNAL, LOCK, MANIFEST, RUNS_CSV, RUNS_PARQUET, SUMMARY_CSV,  # noqa: F401
                                 write_json)

#: Every metric of a run summary the sweep tables carry (empty where undefined).
SWEEP_METRICS = ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss", "theta_norm_max", "theta_norm_final", *STEP_METRICS)
#: Statistics of each metric per group in ``summary.csv``.
STATS = ("mean", "std", "median", "max")


def scenario_hash(scenario: sc.Scenario, axes: dict, mode: str) -> str:
    text = sc.dumps(scenario) + json.dumps({"axes": axes, "mode": mode}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def versions() -> dict:
    import platform

    import numba
    import numpy

    from importlib.metadata import PackageNotFoundError, version

    try:
        own = version("lbkan-fmu")
    except PackageNotFoundError:
        own = "unknown"
    return {"lbkan-fmu": own, "python": platform.python_version(), "numpy": numpy.__version__,
            "numba": numba.__version__}


def write_manifest(folder: Path, digest: str, scenario: sc.Scenario, axes: dict, mode: str, specs,
                   extra: dict) -> None:
    doc = {"hash": digest, "scenario": scenario.source, "axes": axes, "mode": mode,
           "runs": [s.id for s in specs], "versions": versions(), **extra}
    tmp = Path(folder) / (MANIFEST + ".tmp")
    write_json(tmp, doc)
    os.replace(tmp, Path(folder) / MANIFEST)


class Journal:
    """``runs.jsonl``: one JSON line per finished run, flushed as it is written."""

    def __init__(self, folder: Path, fresh: bool):
        path = Path(folder) / JOURNAL
        self.fh = open(path, "w" if fresh else "a", encoding="utf-8")
        if not fresh and path.stat().st_size:
            self.fh.write("\n")      # a line cut short by a kill stays alone, and unreadable

    def append(self, row: dict) -> None:
        self.fh.write(json.dumps(row) + "\n")
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def read_journal(folder: Path) -> dict:
    """The finished runs of ``runs.jsonl`` by id (the last line of an id wins); broken lines skipped."""
    rows = {}
    path = Path(folder) / JOURNAL
    if not path.is_file():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict) and "id" in row:
            rows[row["id"]] = row
    return rows


def _cell(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return repr(v) if isinstance(v, float) else v


def _write_csv(path: Path, rows, columns) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        writer.writerows([_cell(r.get(c)) for c in columns] for r in rows)
    os.replace(tmp, path)


def run_columns(axes) -> list[str]:
    return ["id", "controller", "seed", *axes, *SWEEP_METRICS, "status", "message", "steps", "t_end", "wall_s"]


def write_runs(folder: Path, rows, axes) -> None:
    """``runs.csv`` and, when pyarrow is installed, ``runs.parquet``."""
    columns = run_columns(axes)
    _write_csv(Path(folder) / RUNS_CSV, rows, columns)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    table = {c: [_cell(r.get(c)) if c in axes and isinstance(r.get(c), list) else r.get(c) for r in rows]
             for c in columns}
    pq.write_table(pa.table(table), Path(folder) / RUNS_PARQUET)


def _key(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def group_summary(rows, axes, metrics=SWEEP_METRICS) -> list[dict]:
    """One row per (controller, axis values): runs, count (completed), failures and per metric its
    mean, std, median and max over the completed runs where it is finite (NaN where none is)."""
    groups: dict = {}
    for r in rows:
        key = (r["controller"], *(_key(r.get(a)) for a in axes))
        groups.setdefault(key, []).append(r)
    table = []
    for key, members in groups.items():
        ok = [r for r in members if r.get("status") != "failed"]
        row = {"controller": key[0], **{a: members[0].get(a) for a in axes},
               "runs": len(members), "count": len(ok), "failures": len(members) - len(ok)}
        for m in metrics:
            vals = [r[m] for r in ok if isinstance(r.get(m), (int, float)) and math.isfinite(r[m])]
            row[f"{m}_mean"] = statistics.fmean(vals) if vals else math.nan
            row[f"{m}_std"] = statistics.stdev(vals) if len(vals) > 1 else math.nan
            row[f"{m}_median"] = statistics.median(vals) if vals else math.nan
            row[f"{m}_max"] = max(vals) if vals else math.nan
        table.append(row)
    return table


def write_group_summary(folder: Path, table, axes, metrics=SWEEP_METRICS) -> None:
    columns = ["controller", *axes, "runs", "count", "failures",
               *(f"{m}_{s}" for m in metrics for s in STATS)]
    extra = [c for c in (table[0] if table else {}) if c not in columns]
    _write_csv(Path(folder) / SUMMARY_CSV, table, columns + extra)


def read_runs(folder: Path) -> list[dict]:
    """``runs.csv`` as dicts of strings (empty cells as ``""``)."""
    path = Path(folder) / RUNS_CSV
    if not path.is_file():
        raise ConfigError(f"{folder}: no {RUNS_CSV} (is this a sweep folder?)")
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
