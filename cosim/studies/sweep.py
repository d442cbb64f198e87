"""``lbkan-fmu sweep``: runs over axes × seeds × controllers, resumable, on local workers or Dask.

:func:`sweep` plans the runs (:func:`cosim.config.sweep.plan`: stable ids
from the values each run uses), takes the folder's lock, refuses a folder
holding another sweep unless resuming or forced, writes ``manifest.json``
and runs what is not done yet, appending each finished run to
``runs.jsonl`` as it comes.  Ctrl-C and SIGTERM stop the runs in flight
(their workers are killed, their temporary folders removed) and the tables
of what is done are still written; the caller exits 130.  A run that fails
(divergence, plant error, crash, timeout) is a failed row with its reason,
and the sweep goes on.  ``compare`` is the sweep with no axes.
"""

from __future__ import annotations

import shutil
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from cosim.config import scenario as sc
from cosim.config.sweep_plan import plan
from cosim.errors import ConfigError, RunError
from cosim.storage.names import RUNS, SUMMARY, SUMMARY_CSV, make_dir, write_json
from cosim.storage.run_folder import write_summary
from cosim.storage.sweep_files import (JOURNAL, MANIFEST, RUNS_CSV, RUNS_PARQUET, Journal, Lock, check_folder,
                                       group_summary, read_journal, scenario_hash, write_group_summary,
                                       write_manifest, write_runs)
from cosim.run.isolate import run_one
from cosim.storage.folders import check_resume
from cosim.studies.sweep_runs import check_task, failed_row, run_folder, run_spec, temporary, warm_up

EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class Options:
    """How a sweep runs (none of it changes a number)."""

    workers: int = 1
    executor: str = "local"
    scheduler: str | None = None
    resume: bool = False
    retry_failed: bool = False
    force: bool = False
    timeout: float | None = None
    keep: str = "all"
    #: Refuse a sweep of more runs, from the axis lengths, before planning it (``--max-runs``; None: no limit).
    max_runs: int | None = None


@dataclass
class SweepResult:
    """The rows of the finished runs (plan order), the groups of ``summary.csv``, what happened."""

    rows: list
    groups: list
    specs: list
    interrupted: bool = False
    wall_s: float = 0.0
    reused: int = 0
    axes: dict = field(default_factory=dict)

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r.get("status") == "failed"]


class _Terminated(KeyboardInterrupt):
    pass


def _on_sigterm(signum, frame):
    raise _Terminated()


def _clean(out: Path, everything: bool) -> None:
    """Remove temporaries left by a killed sweep; with ``everything`` (``--force``) the earlier sweep too."""
    runs = out / RUNS
    if everything:
        shutil.rmtree(runs, ignore_errors=True)
        for name in (MANIFEST, JOURNAL, RUNS_CSV, RUNS_PARQUET, SUMMARY, SUMMARY_CSV):
            (out / name).unlink(missing_ok=True)
    if runs.is_dir():
        for tmp in runs.glob("*/.*.tmp"):
            shutil.rmtree(tmp, ignore_errors=True)
    tmp_root = out / ".tmp"
    shutil.rmtree(tmp_root, ignore_errors=True)


def _executor(options: Options, todo, shared, tmp_root: Path, client=None):
    from cosim.run.pool import run_chunked

    args = [(s,) for s in todo]
    if options.executor == "dask":
        from cosim.run.dask_pool import run_dask

        return run_dask(run_spec, shared, args, options.workers, options.scheduler, client=client)
    return run_chunked(run_spec, shared, args, options.workers, options.timeout, tmp_root)


def _check(base: sc.Scenario, kinds, seed: int) -> None:
    check = run_one(check_task, (base, kinds, seed))
    if check.status == "error":
        raise (ConfigError if check.error_type == "config" else RunError)(check.message)
    if check.status != "ok":
        raise RunError(f"building the controllers failed: {check.message or check.signal_name}")


def sweep(base: sc.Scenario, axes: dict, mode: str, kinds, seeds, out: Path, options: Options = Options(),
          progress=None, write_tables: bool = True, plan_progress=None) -> SweepResult:
    """Run the sweep into ``out``; return its rows (also after an interrupt: ``interrupted``).

    Parameters
    ----------
    axes : dict of str to list
        Scenario keys and their values; ``mode`` ``"product"`` or ``"zip"``.
    kinds, seeds : sequence
        The controllers and the seeds (axes too).
    progress : callable, optional
        ``progress(done, failed, running, total)`` after every finished run.
    write_tables : bool
        ``summary.csv`` grouped by the axes (``compare`` writes its own).
    plan_progress : callable, optional
        ``plan_progress(done, total)`` while a sweep of more than 10⁴ points is planned.
    """
    if options.keep not in ("all", "summary"):
        raise ConfigError(f"--keep {options.keep!r}: expected all or summary")
    if options.executor not in EXECUTORS:
        raise ConfigError(f"--executor {options.executor!r}: expected one of {', '.join(EXECUTORS)}")
    specs = plan(base, axes, mode, kinds, seeds, options.max_runs, plan_progress)
    digest = scenario_hash(base, axes, mode)
    out = make_dir(out)
    client = None
    if options.executor == "dask":            # an unreachable scheduler is refused before the folder is touched
        from cosim.run.dask_pool import client_for, close

        client = client_for(options.scheduler, options.workers)
    try:
        return _sweep(base, axes, mode, kinds, seeds, out, options, progress, write_tables, specs, digest, client)
    finally:
        if client is not None:
            close(client)


def _sweep(base, axes, mode, kinds, seeds, out, options, progress, write_tables, specs, digest, client):
    with Lock(out):
        resuming = check_folder(out, digest, options.resume, options.force)
        if resuming:            # the same sweep only: other controllers or seeds are another batch
            check_resume(out, list(kinds), [seeds[0], seeds[-1] + 1] if seeds else [])
        wanted = {s.id for s in specs}
        done = {k: v for k, v in read_journal(out).items() if k in wanted} if resuming else {}
        if options.retry_failed:
            done = {k: v for k, v in done.items() if v.get("status") != "failed"}
        reused = len(done)
        todo = [s for s in specs if s.id not in done]
        if todo:        # a scenario the controllers cannot be built for is refused before the folder changes
            _check(base, kinds, seeds[0])
        _clean(out, everything=not resuming)
        write_manifest(out, digest, base, axes, mode, specs,
                       {"controllers": list(kinds), "seeds": [seeds[0], seeds[-1] + 1] if seeds else [],
                        "keep": options.keep})
        journal = Journal(out, fresh=not resuming)
        for r in done.values():
            journal.append(r)           # the journal of a resumed sweep stays whole after a retry
        interrupted = False
        start = time.perf_counter()
        old = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            if todo:
                if options.executor == "local":
                    warm_up(base, kinds)
                _run(options, todo, (base, out, options.keep), out, done, journal, progress, len(specs), reused,
                     client)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            signal.signal(signal.SIGTERM, old)
            journal.close()
            # The workers are gone by now (killed on an interrupt): their half-written run folders too.
            _clean(out, everything=False)
        wall = time.perf_counter() - start
        rows = [done[s.id] for s in specs if s.id in done]
        groups = group_summary(rows, list(axes))
        write_runs(out, rows, list(axes))
        if write_tables:
            write_group_summary(out, groups, list(axes))
            write_json(out / SUMMARY, {"axes": axes, "mode": mode, "interrupted": interrupted, "wall_s": wall,
                                       "workers": options.workers, "runs": rows})
    return SweepResult(rows, groups, specs, interrupted, wall, reused, axes)


def _run(options, todo, shared, out, done, journal, progress, total, reused, client) -> None:
    tmp_root = make_dir(out / ".tmp")
    failed = sum(r.get("status") == "failed" for r in done.values())
    if progress:
        progress(reused, failed, min(options.workers, len(todo)), total)
    results = _executor(options, [_spec_tuple(s) for s in todo], shared, tmp_root, client)
    try:
        _collect(results, todo, options, out, done, journal, progress, total, failed)
    finally:
        results.close()             # an interrupt: the workers are killed here, not when collected


def _collect(results, todo, options, out, done, journal, progress, total, failed) -> None:
    for i, res in results:
        spec = _spec_tuple(todo[i])
        if res.status == "ok":
            r = res.value
        else:
            r = failed_row(spec, res)
            if options.keep == "all":
                folder = run_folder(out, spec[1])
                kept = _keep_crashed(folder) if res.status == "crashed" else {}
                write_summary(folder, {**r, "status": "failed", **kept})
        failed += r.get("status") == "failed"
        done[r["id"]] = r
        journal.append(r)
        if progress:
            left = total - len(done)
            progress(len(done), failed, min(options.workers, left), total)


def _keep_crashed(folder: Path) -> dict:
    """The samples a crashed run's process had written (every complete chunk), moved into its folder;
    :func:`cosim.storage.chunks.recover`'s summary keys."""
    from cosim.storage.chunks import recover

    tmp = temporary(folder)
    if not tmp.is_dir():
        return {"samples_kept": 0, "t_last_good": None}
    kept = recover(tmp)
    shutil.rmtree(folder, ignore_errors=True)
    tmp.rename(folder)
    return kept


def _spec_tuple(s) -> tuple:
    return (s.index, s.id, s.controller, s.seed, s.params)
