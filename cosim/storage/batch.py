"""The batch folder of ``compare`` / ``reproduce`` (:mod:`cosim.storage.names`): written and read here.

Writing: :func:`write_batch` (``summary.csv``, ``summary.json`` with a
``runs`` list, ``scenario.toml``), :func:`write_table` (``reproduce``'s
``table1.md`` and ``table1.csv``); each run's folder is
:func:`cosim.storage.run_folder.write_run`'s.  Reading: :func:`is_batch`
tells a batch from a run folder, :func:`batch_runs` lists its runs in its
order and :func:`controller_order` their controllers.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from cosim.config import scenario as sc
from cosim.storage.names import (RUNS, SCENARIO, SUMMARY, SUMMARY_CSV, TABLE_CSV, TABLE_MD, TIMESERIES, make_dir,
                                 run_dir, write_json)
from cosim.storage.run_folder import Run, check_dir, read_json
from lbkan_fmu.errors import ConfigError

#: The metrics of a run summary a batch aggregates (mean and std per controller).
METRICS = ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss")
#: The step and input metrics of a run summary (docs/guide/metrics.md), aggregated alike: ``compare``'s
#: second table; the step-response ones are the worst channel's, null without a step reference.
STEP_METRICS = ("steady_error", "control_effort", "u_variation", "saturation_time", "rise_time",
                "settling_time", "overshoot")
#: What ``summary.json`` of a batch keeps of each run's summary.
RUN_KEYS = ("controller", "seed", "status", "message", *METRICS, *STEP_METRICS, "steps", "wall_s")


def _write_csv(path: Path, rows, fieldnames) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fieldnames)
        writer.writeheader()
        writer.writerows(rows)


def write_batch(out: Path, scenario: sc.Scenario, table, improvement, runs, wall, workers) -> None:
    """``scenario.toml``, ``summary.csv`` (``table``: one row per controller) and ``summary.json``."""
    out = make_dir(out)
    (out / SCENARIO).write_text(sc.dumps(scenario), encoding="utf-8")
    _write_csv(out / SUMMARY_CSV, table, list(table[0]))
    doc = {"controllers": table, "rms_f_improvement_percent": improvement, "wall_s": wall, "workers": workers,
           "runs": [{k: r.get(k) for k in RUN_KEYS} for r in runs]}
    write_json(out / SUMMARY, doc)


def write_table(out: Path, markdown: str, rows, improvement) -> None:
    """``table1.md`` (``markdown``) and ``table1.csv`` (``rows`` and each row's rms_f improvement)."""
    (out / TABLE_MD).write_text(markdown + "\n", encoding="utf-8")
    _write_csv(out / TABLE_CSV,
               [{**r, "rms_f_improvement_percent": improvement.get(r["controller"], "")} for r in rows],
               list(rows[0]) + ["rms_f_improvement_percent"])


def is_batch(folder: Path) -> bool:
    """A compare/reproduce folder: a ``runs/`` subfolder or a summary with a ``runs`` list."""
    folder = Path(folder)
    if (folder / RUNS).is_dir():
        return True
    summary = folder / SUMMARY
    if summary.is_file() and not (folder / TIMESERIES).is_file():
        try:
            return isinstance(json.loads(summary.read_text(encoding="utf-8")).get("runs"), list)
        except (OSError, ValueError, AttributeError):
            return False
    return False


def batch_runs(folder: Path) -> list[Run]:
    """The run folders of a batch, in the order of its ``summary.json`` (or sorted, without one)."""
    folder = check_dir(folder)
    summary_path = folder / SUMMARY
    runs = []
    if summary_path.is_file():
        doc = read_json(summary_path)
        for entry in doc.get("runs") or []:
            kind, seed = entry.get("controller"), entry.get("seed")
            if kind is None or seed is None:
                continue
            sub = folder / RUNS / entry["id"] if isinstance(entry.get("id"), str) else run_dir(folder, kind, seed)
            path = sub / SUMMARY
            full = read_json(path) if path.is_file() else {}
            runs.append(Run(sub, {**entry, **full, "status": entry.get("status") or full.get("status")}))
    if not runs:
        if not (folder / RUNS).is_dir():
            raise ConfigError(f"{folder}: no runs/ folder and no runs in summary.json (is this a compare folder?)")
        for sub in sorted((folder / RUNS).glob("*/seed*")):
            if sub.is_dir():
                runs.append(Run(sub))
        runs.sort(key=lambda r: (r.controller, r.seed if isinstance(r.seed, int) else 0))
    if not runs:
        raise ConfigError(f"{folder}/runs: no run folders (expected runs/<controller>/seed<N>/)")
    return runs


def controller_order(runs) -> list[str]:
    """Controllers in order of first appearance (the batch's order)."""
    order = []
    for r in runs:
        if r.controller not in order:
            order.append(r.controller)
    return order
