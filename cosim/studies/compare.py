"""Batches of seeded runs: several controllers on the same scenarios, spread over processes.

Every (controller, seed) pair is one run of a sweep without axes
(:mod:`cosim.studies.sweep`, on the worker pool of :mod:`cosim.run.pool`),
writing its own folder ``runs/<controller>/seed<N>/``
with the files of ``lbkan-fmu run``.  For a given seed every controller sees
the same ``x(0)`` and the same trajectory (:func:`cosim.run.build.streams`), and
the results do not depend on the number of workers.  A run that fails — a
divergence, a plant error, a crash of the process — is marked failed and the
others go on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from cosim.config import scenario as sc
from lbkan_fmu import registry
from cosim.storage.batch import METRICS, STEP_METRICS, write_batch
from cosim.storage.folders import Lock, check_resume
from cosim.storage.names import make_dir, plus_minus
from cosim.storage.sweep_files import group_summary
from cosim.studies.sweep import Options, sweep


@dataclass(frozen=True)
class BatchResult:
    """Per-run rows (task order), per-controller aggregates and the wall time."""

    runs: list
    table: list
    improvement: dict
    wall_s: float
    interrupted: bool = False


def aggregate(kinds, runs) -> tuple[list, dict]:
    """Per controller: runs, completed (``count``), failures and mean, std, median, max of each metric."""
    groups = {g["controller"]: g for g in group_summary(runs, [])}
    table = []
    for kind in kinds:
        g = groups.get(kind) or group_summary([{"controller": kind, "status": "failed"}], [])[0] | \
            {"runs": 0, "count": 0, "failures": 0}
        table.append({"controller": kind, "runs": g["runs"], "completed": g["count"],
                      **{k: v for k, v in g.items() if k not in ("controller", "runs")}})
    # "% lower than" only between estimators: the LQR and "none" make no estimate Φ̂, so
    # their rms_f (‖f‖ itself, or undefined) is nothing to compare an estimate with.
    first = table[0]["rms_f_mean"]
    estimates = lambda row: registry.estimates(row["controller"]) and _finite(row["rms_f_mean"])
    improvement = {} if not estimates(table[0]) else {
        row["controller"]: 100.0 * (row["rms_f_mean"] - first) / row["rms_f_mean"]
        for row in table[1:] if estimates(row) and row["rms_f_mean"] > 0}
    return table, improvement


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def batch_kinds(scenario: sc.Scenario, given, warn=None) -> list:
    """The controllers a compare of ``scenario`` runs (``given``: ``--controllers``, or None: the
    registry's defaults, :func:`lbkan_fmu.registry.defaults`).

    A scenario whose ``[controller] kind`` is ``"fmu"`` names the controller
    FMU it is about: without ``--controllers`` that is what runs; a
    ``--controllers`` without ``fmu`` runs as asked, and ``warn(text)`` is told
    that the FMU does not.
    """
    kind = scenario.controller.kind
    if not registry.has_role(kind, registry.FMU):
        return list(given or registry.defaults())
    if given is None:
        return [kind]
    if kind not in given and warn is not None:
        names = ",".join(given)
        warn(f"{scenario.source}: [controller] kind = \"{kind}\" ({scenario.controller.fmu}) is not run: "
             f"--controllers {names} does not name it (add it: --controllers {kind},{names})")
    return list(given)


def compare(scenario: sc.Scenario, kinds, runs: int, seed0: int, workers: int, out: Path, progress=None,
            options: Options | None = None) -> BatchResult:
    """Run every controller in ``kinds`` on seeds ``seed0 … seed0 + runs − 1``; write the batch files.

    The sweep with no axes (:func:`cosim.studies.sweep.sweep`): ``options``
    for resuming, a timeout or Dask, ``progress`` as there.
    """
    import dataclasses

    options = dataclasses.replace(options or Options(), workers=workers)
    with Lock(make_dir(out), "compare"):        # held until the batch files are written too
        if options.resume and not options.force:
            check_resume(out, list(kinds), [seed0, seed0 + runs])
        res = sweep(scenario, {}, "product", list(kinds), list(range(seed0, seed0 + runs)), out, options, progress,
                    write_tables=False)
        table, improvement = aggregate(kinds, res.rows)
        write_batch(out, scenario, table, improvement, res.rows, res.wall_s, workers)
    return BatchResult(res.rows, table, improvement, res.wall_s, res.interrupted)


def metric_heads(steady_from: float) -> list[str]:
    """The headings of the metric columns of a batch table (:data:`cosim.storage.batch.METRICS`)."""
    return ["rms_e", "rms_f", f"rms_e (t≥{steady_from:g}s)", f"rms_f (t≥{steady_from:g}s)"]


def metric_cells(row: dict) -> list[str]:
    """``mean ± std`` of each metric of a group's row (``<metric>_mean``, ``<metric>_std``)."""
    return [plus_minus(row[m + "_mean"], row[m + "_std"]) for m in METRICS]


def step_metric_heads(steady_from: float) -> list[str]:
    """The headings of the second table's columns (:data:`cosim.storage.batch.STEP_METRICS`)."""
    return [f"max|e| (t≥{steady_from:g}s)", "∫‖u‖²dt", "TV(u)", "saturated (s)", "rise (s)", "settling (s)",
            "overshoot (%)"]


def step_metric_cells(row: dict) -> list[str]:
    """``mean ± std`` (4 significant digits) of each step metric of a group's row; ``--`` where undefined
    (no completed run has it: the step-response ones without a step reference)."""
    out = []
    for m in STEP_METRICS:
        mean = row.get(m + "_mean")
        out.append("--" if mean is None or not math.isfinite(mean) else plus_minus(mean, row[m + "_std"], ".4g"))
    return out


def text_table(head: list, rows: list) -> list[str]:
    """Columns padded to their widest cell, a rule under the heading: the lines of a terminal table."""
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()
    return [line(head), line(["-" * w for w in widths]), *map(line, rows)]


def format_table(result: BatchResult, steady_from: float) -> str:
    """The comparison as a terminal table (mean ± std over the completed runs)."""
    rows = [[r["controller"], f"{r['completed']}/{r['runs']}", *metric_cells(r)] for r in result.table]
    text = text_table(["controller", "runs", *metric_heads(steady_from)], rows)
    first = result.table[0]["controller"]
    for other, pct in result.improvement.items():
        text.append(f"{first}: rms_f {abs(pct):.1f} % {'lower' if pct >= 0 else 'higher'} than {other}")
    steps = [[r["controller"], *step_metric_cells(r)] for r in result.table]
    text += ["", *text_table(["controller", *step_metric_heads(steady_from)], steps)]
    for r in result.runs:
        if r["status"] == "failed":
            text.append(f"failed: {r['controller']} seed {r['seed']}: {r['message']}")
    return "\n".join(text)
