"""The command-line side of ``sweep`` and of the batch options ``compare`` shares.

Kept out of :mod:`cosim.cli` (which imports this lazily): the ``sweep``
parser, the execution options (workers, executor, resume, timeout), the
progress bar of a batch and the reading of a ``[sweep]`` table.
"""

from __future__ import annotations

import sys
from pathlib import Path

from lbkan_fmu import registry

EXIT_OK, EXIT_RUN_FAILED, EXIT_INTERRUPTED = 0, 1, 130
#: ``--max-runs`` by default: a sweep of more runs is refused at once (a typo's 10⁶ points would run for days).
MAX_RUNS = 100_000


def plan_report(stream=None):
    """``progress(done, total)`` of the planner: a line on stderr at every tenth and at the end."""
    import time

    stream = stream or sys.stderr
    start, step = time.perf_counter(), [0]

    def update(done: int, total: int) -> None:
        tenth = 10 * done // max(total, 1)
        if tenth > step[0]:         # each tenth once, the last at the end
            step[0] = tenth
            print(f"lbkan-fmu: planning the sweep: {done:,} of {total:,} runs ({time.perf_counter() - start:.1f} s)",
                  file=stream, flush=True)

    return update


def batch_bar(label: str):
    """``progress(done, failed, running, total)`` as one tqdm bar (rate, ETA) on a terminal; None otherwise."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = None

    def update(done: int, failed: int, running: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, initial=done, desc=label, unit="run", leave=True, smoothing=0.1)
        bar.set_postfix_str(f"failed {failed}, running {running}", refresh=False)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return update


def batch_options(args):
    """The :class:`cosim.studies.sweep.Options` of the command line."""
    import os

    from cosim.studies.sweep import Options

    return Options(workers=args.workers or os.cpu_count() or 1, executor=args.executor, scheduler=args.scheduler,
                   resume=args.resume, retry_failed=args.retry_failed, force=args.force,
                   timeout=args.timeout_per_run, keep=getattr(args, "keep", "all"),
                   max_runs=getattr(args, "max_runs", None))


#: Groups a sweep prints at most (the rest are in summary.csv).
TOP_ROWS = 20


def _cell(v) -> str:
    import json

    return f"{v:g}" if isinstance(v, float) else json.dumps(v) if isinstance(v, (list, dict)) else str(v)


def format_groups(groups: list, axes, steady_from: float, top: int = TOP_ROWS) -> str:
    """The sweep's ``summary.csv`` as ``compare``'s table: a row per controller and axis values.

    Above ``top`` groups, the ``top`` of least steady-state tracking error
    (``rms_e_ss`` mean, else ``rms_e`` when no run reached the steady window;
    undefined last) and a line saying so.
    """
    import math

    from cosim.studies.compare import metric_cells, metric_heads, text_table

    shown, by = groups, None
    if len(groups) > top:
        finite = lambda g, m: math.isfinite(g[m + "_mean"])
        m = "rms_e_ss" if any(finite(g, "rms_e_ss") for g in groups) else "rms_e"
        by = "rms_e" + (f" (t≥{steady_from:g}s)" if m == "rms_e_ss" else "")
        shown = sorted(groups, key=lambda g: (not finite(g, m), g[m + "_mean"] if finite(g, m) else 0.0))[:top]
    rows = [[g["controller"], *("" if g.get(a) is None else _cell(g[a]) for a in axes), f"{g['count']}/{g['runs']}",
             *metric_cells(g)] for g in shown]
    text = text_table(["controller", *axes, "runs", *metric_heads(steady_from)], rows)
    if len(groups) > top:
        text.append(f"... the {top} of lowest {by} of {len(groups)} groups shown; all in summary.csv")
    return "\n".join(text)


def add_batch_arguments(parser, positive_int, positive_float) -> None:
    """How sweep and compare run: workers, executor, resume, timeout."""
    parser.add_argument("--workers", type=positive_int, metavar="W", help="processes (default: the number of CPUs)")
    parser.add_argument("--executor", choices=("local", "dask"), default="local",
                        help="local: a process pool (default); dask: dask.distributed (pip install 'lbkan-fmu[dask]')")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="with --executor dask: an existing scheduler "
                        "(tcp://host:port; default: a LocalCluster of --workers processes)")
    parser.add_argument("--resume", action="store_true", help="continue the batch in --out: skip finished runs")
    parser.add_argument("--retry-failed", action="store_true", help="with --resume: rerun failed runs too")
    parser.add_argument("--force", action="store_true", help="start over in an --out that holds another batch")
    parser.add_argument("--timeout-per-run", type=positive_float, metavar="S",
                        help="a run taking longer is stopped and marked failed (local executor; default: no limit)")


def add_sweep_parser(sub, scenario_arguments, controller_list, positive_int, positive_float, func) -> None:
    swp = sub.add_parser("sweep", help="runs over scenario values x seeds x controllers (resumable, Dask)",
                         description="Run a sweep: every point of the axes (a [sweep] table of the scenario, "
                                     "--set KEY=V1,V2,...; product or --zip) x --runs seeds x --controllers; "
                                     "write runs.csv (one row per run), summary.csv (per point), manifest.json "
                                     "and, with --keep all, one folder per run.")
    scenario_arguments(swp, "first seed (default: [run] seed)")
    swp.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2,..",
                     help="an axis: a scenario key and its TOML values (repeat; adds to or replaces the file's; "
                          "default: the file's [sweep] axes only)")
    swp.add_argument("--zip", action="store_true", help="zip the axes (equal lengths) instead of their product")
    swp.add_argument("--runs", type=positive_int, metavar="N", help="seeds per point (default: [sweep] runs, else 1)")
    swp.add_argument("--controllers", type=controller_list, metavar="A,B,..",
                     help=f"controllers ({','.join(registry.names())}; default: [sweep] controllers, else "
                          "[controller] kind)")
    add_batch_arguments(swp, positive_int, positive_float)
    swp.add_argument("--keep", choices=("summary", "all"), default="all",
                     help="all: a folder per run (default); summary: only the rows of runs.csv")
    swp.add_argument("--max-runs", type=positive_int, default=MAX_RUNS, metavar="N",
                     help=f"refuse a sweep of more runs, counted from the axis lengths before anything starts "
                          f"(default {MAX_RUNS})")
    swp.add_argument("--dry-run", action="store_true",
                     help="check and plan the sweep, print how many runs it has; run and write nothing")
    swp.add_argument("--out", metavar="DIR", help="output folder (default: results/sweep-<time>)")
    swp.set_defaults(func=func)


def read_sweep_file(path, fmu_dir=None):
    """``(scenario or path, [sweep] table)``: a file with a ``[sweep]`` table is loaded without it."""
    import os

    from cosim.config import scenario as sc

    if path is None:
        return None, {}
    data = sc.read_toml(path)
    if "sweep" not in data:
        return path, {}
    table = data.pop("sweep")
    fmu_dir = fmu_dir or os.environ.get("LBKAN_FMU_DIR") or None
    return sc.from_dict(data, source=str(path), base=Path(path).parent, fmu_dir=fmu_dir), table


def _dry_run(scen, axes: dict, mode: str, kinds: list, seeds: list, options) -> int:
    """``--dry-run``: every check of the sweep and its plan, a line saying what it would run; nothing written."""
    from cosim.config.sweep_plan import plan

    specs = plan(scen, axes, mode, kinds, seeds, options.max_runs, plan_report())
    sizes = ", ".join(f"{k} ({len(v)})" for k, v in axes.items()) or "no axes"
    print(f"{len(specs)} runs planned: {sizes}, {mode}; controllers {', '.join(kinds)}; "
          f"{len(seeds)} seeds per point (--dry-run: nothing run, nothing written)")
    return EXIT_OK


def run_sweep(args, load_scenario, out: Path) -> int:
    from cosim.config.sweep import parse_set, sweep_table
    from cosim.config.sweep_plan import SEED_AXIS
    from cosim.errors import ConfigError
    from cosim.studies.sweep import sweep

    source, table = read_sweep_file(args.scenario, args.fmu_dir)
    scen = load_scenario(source, args.duration, args.decimate, args.init or (), args.fmu_dir)
    axes, opts = sweep_table(table, str(args.scenario)) if table else ({}, {})
    given = {}
    for text in args.set:
        key, values = parse_set(text)
        if key in given:            # the last one would win silently
            raise ConfigError(f"--set {key} is given twice ({given[key]!r} and {text!r}): give all its values "
                              f"in one --set {key}=V1,V2,...")
        given[key] = text
        axes[key] = values          # replaces the [sweep] table's axis of that key
    if SEED_AXIS in axes and args.seed is not None:
        raise ConfigError(f"--seed and the sweep axis {SEED_AXIS} are alternatives: the axis gives each run's seed")
    mode = "zip" if args.zip else opts.get("mode", "product")
    kinds = args.controllers or opts.get("controllers") or [scen.controller.kind]
    runs = args.runs or opts.get("runs", 1)
    if not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"{args.scenario}: sweep.runs: expected a positive integer, got {runs!r}")
    seed = scen.run.seed if args.seed is None else args.seed
    options = batch_options(args)
    if getattr(args, "dry_run", False):
        return _dry_run(scen, axes, mode, list(kinds), list(range(seed, seed + runs)), options)
    res = sweep(scen, axes, mode, list(kinds), list(range(seed, seed + runs)), out, options, batch_bar("sweep"),
                plan_progress=plan_report())
    failed = res.failed
    print(f"{len(res.specs)} runs ({len(res.rows)} done, {len(failed)} failed"
          f"{f', {res.reused} from before' if res.reused else ''}), {options.workers} workers "
          f"({options.executor}), {res.wall_s:.1f} s")
    if res.groups:
        print(format_groups(res.groups, list(axes), scen.run.steady_from))
    for r in failed[:10]:
        print(f"failed: {r['id']}: {r.get('message')}")
    if len(failed) > 10:
        print(f"... and {len(failed) - 10} more failed runs (see runs.csv)")
    print(f"results   {out}/  (runs.csv, summary.csv, manifest.json)")
    if res.interrupted:
        print(f"lbkan-fmu: interrupted: {len(res.rows)} of {len(res.specs)} runs done (--resume continues)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_RUN_FAILED if failed else EXIT_OK
