"""Batches of seeded runs: several controllers on the same scenarios, spread over processes.

Every (controller, seed) pair is one task, run in its own child process
(:mod:`cosim.run.isolate`), writing its own folder ``runs/<controller>/seed<N>/``
with the files of ``lbkan-fmu run``.  For a given seed every controller sees
the same ``x(0)`` and the same trajectory (:func:`cosim.run.runner.streams`), and
the results do not depend on the number of workers.  A run that fails — a
divergence, a plant error, a crash of the process — is marked failed and the
others go on.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from cosim.config import scenario as sc
from cosim.results.batch import METRICS, write_batch
from cosim.results.names import FMU_LOG, run_dir
from cosim.results.run_folder import write_summary
from cosim.run.isolate import ProgressObserver, run_many, run_one
from cosim.run.runner import execute, setup, write_results


def run_task(scenario: sc.Scenario, kind: str, seed: int, out: Path, progress=None) -> dict:
    """One run of a batch, executed in a child process; writes ``out`` and returns the summary."""
    scenario = scenario.replace(controller__kind=kind)
    fmu = scenario.plant.kind == "fmu"
    observers = [ProgressObserver(progress)] if progress is not None and fmu else []
    if fmu:
        out.mkdir(parents=True, exist_ok=True)
    summary, rec, _, _ = execute(scenario, seed, kind=kind, observers=observers,
                                 log_file=out / FMU_LOG if fmu else None)
    write_results(out, scenario, summary, rec)
    return summary


def check_task(scenario: sc.Scenario, kinds, seed: int, progress=None) -> None:
    """Build (and free) every controller once, so that configuration errors surface before the batch."""
    for kind in kinds:
        setup(scenario, seed, kind).plant.close()


def warm_up(scenario: sc.Scenario, kinds) -> None:
    """Load every kernel and module the runs need into this process before forking.

    The children are forked from it and inherit the loaded machine code, so
    each run starts at once instead of loading the JIT cache (and importing
    python-control) again.  A one-step run on the built-in plant; for FMU
    plants only the imports, so that no FMU code runs in the parent.
    """
    one_step = scenario.replace(run__duration=scenario.run.step)
    for kind in kinds:
        if scenario.plant.kind == "four_state":
            execute(one_step, 0, kind=kind)
        elif kind == "lqr":
            import lbkan_fmu.linear  # noqa: F401


def failed_summary(kind: str, seed: int, result) -> dict:
    """The summary written for a run whose process did not return one."""
    if result.status == "crashed":
        message = f"the process crashed ({result.signal_name}) at t = {result.t_reached:g} s"
    else:
        message = result.message.strip().splitlines()[-1] if result.message else result.status
    return {"controller": kind, "seed": seed, "status": "failed", "message": message,
            **{m: math.nan for m in METRICS}}


def run_batch(tasks, workers: int) -> list[dict]:
    """Run ``(scenario, kind, seed, folder)`` tasks in child processes; one summary per task.

    A task whose process fails or crashes gets a failed summary (also written
    to its folder); the others are unaffected.
    """
    summaries = []
    for (_, kind, seed, folder), res in zip(tasks, run_many(run_task, tasks, workers)):
        if res.status == "ok":
            summaries.append(res.value)
            continue
        s = failed_summary(kind, seed, res)
        write_summary(folder, s)
        summaries.append(s)
    return summaries


@dataclass(frozen=True)
class BatchResult:
    """Per-run summaries (task order), per-controller aggregates and the wall time."""

    runs: list
    table: list
    improvement: dict
    wall_s: float


def aggregate(kinds, runs) -> tuple[list, dict]:
    """Mean and standard deviation per controller over its completed runs."""
    table = []
    for kind in kinds:
        ok = [r for r in runs if r["controller"] == kind and r["status"] != "failed"]
        row = {"controller": kind, "runs": sum(r["controller"] == kind for r in runs), "completed": len(ok)}
        for m in METRICS:
            vals = [r[m] for r in ok if r[m] is not None and math.isfinite(r[m])]
            row[f"{m}_mean"] = statistics.fmean(vals) if vals else math.nan
            row[f"{m}_std"] = statistics.stdev(vals) if len(vals) > 1 else math.nan
        table.append(row)
    first = table[0]["rms_f_mean"]
    improvement = {row["controller"]: 100.0 * (row["rms_f_mean"] - first) / row["rms_f_mean"]
                   for row in table[1:] if math.isfinite(row["rms_f_mean"]) and row["rms_f_mean"] > 0}
    return table, improvement


def compare(scenario: sc.Scenario, kinds, runs: int, seed0: int, workers: int, out: Path) -> BatchResult:
    """Run every controller in ``kinds`` on seeds ``seed0 … seed0 + runs − 1``; write the batch files."""
    seeds = list(range(seed0, seed0 + runs))
    check = run_one(check_task, (scenario, kinds, seeds[0]))
    if check.status == "error":
        from lbkan_fmu.errors import ConfigError, RunError

        raise (ConfigError if check.error_type == "config" else RunError)(check.message)
    tasks = [(scenario, kind, seed, run_dir(out, kind, seed)) for kind in kinds for seed in seeds]
    warm_up(scenario, kinds)
    start = time.perf_counter()
    summaries = run_batch(tasks, workers)
    wall = time.perf_counter() - start
    table, improvement = aggregate(kinds, summaries)
    write_batch(out, scenario, table, improvement, summaries, wall, workers)
    return BatchResult(summaries, table, improvement, wall)


def format_table(result: BatchResult, steady_from: float) -> str:
    """The comparison as a terminal table (mean ± std over the completed runs)."""
    pm = lambda row, m: f"{row[m + '_mean']:.4f} ± {row[m + '_std']:.4f}"
    head = ["controller", "runs", "rms_e", "rms_f", f"rms_e (t≥{steady_from:g}s)", f"rms_f (t≥{steady_from:g}s)"]
    rows = [[r["controller"], f"{r['completed']}/{r['runs']}", *(pm(r, m) for m in METRICS)] for r in result.table]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()
    text = [line(head), line(["-" * w for w in widths]), *map(line, rows)]
    first = result.table[0]["controller"]
    for other, pct in result.improvement.items():
        text.append(f"{first}: rms_f {abs(pct):.1f} % {'lower' if pct >= 0 else 'higher'} than {other}")
    for r in result.runs:
        if r["status"] == "failed":
            text.append(f"failed: {r['controller']} seed {r['seed']}: {r['message']}")
    return "\n".join(text)
