"""The ``lbkan-fmu`` console script.

Exit codes: 0 success; 2 usage or configuration error (a one-line message
naming the file, key or argument, found before any work starts); 1 a run
that failed (divergence, a plant error or crash) or whose results could not
all be written; 130 interrupted (SIGINT/SIGTERM: what was done is written);
141 standard output closed early (``| head``): quiet, as a Unix tool ended by SIGPIPE.
The argument parser is :mod:`cosim.cli.parser`; the commands on folders and FMU files
(``plot``, ``explain``, ``fmu build|info``) are :mod:`cosim.cli.tools`.  Heavy modules are imported inside the subcommands so that
``--help`` and start-up stay fast.
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path

from cosim.cli.parser import EXIT_CONFIG, EXIT_OK, EXIT_RUN_FAILED
from cosim.cli.process import EXIT_STDOUT_CLOSED, collector_paused, exit_now, stdout_closed
from cosim.cli.tools import checked_out, cmd_explain, cmd_fmu_build, cmd_fmu_info, cmd_plot, usage_error
from lbkan_fmu import registry


#: The commands the parser dispatches to (those of :mod:`cosim.cli.tools` re-exported), and the entry point.
__all__ = ["main", "build_parser", "load_scenario", "check_inits", "cmd_run", "cmd_compare", "cmd_sweep",
           "cmd_init_search", "cmd_reproduce", "cmd_fmu_export", "cmd_plot", "cmd_explain", "cmd_fmu_build",
           "cmd_fmu_info"]


def load_scenario(path: str | None, duration: float | None = None, decimate: int | None = None, inits=(),
                  fmu_dir: str | None = None, kinds=None):
    """The scenario file (or the embedded paper default) with command-line overrides applied.

    ``inits``: files of ``init-search``, each applied to the network it is for
    (and checked against it here, before anything runs; a file for a network
    not among ``kinds``, default ``[controller] kind``, is an error).  ``fmu_dir`` (else
    ``$LBKAN_FMU_DIR``): the folder a relative ``[plant] fmu`` names a file in.
    """
    import os

    from cosim.config import scenario as sc

    if isinstance(path, sc.Scenario):          # already loaded (a sweep file without its [sweep] table)
        scen = path
    else:
        scen = sc.Scenario() if path is None else sc.load(path, fmu_dir or os.environ.get("LBKAN_FMU_DIR") or None)
    from cosim.run.plant_setup import check_fmu_files

    check_fmu_files(scen, fmu_dir or os.environ.get("LBKAN_FMU_DIR") or None)   # the file and key named
    if duration is not None:
        scen = scen.replace(run__duration=duration)
    if decimate is not None:
        scen = scen.replace(run__record_every=decimate)
    if inits:
        from cosim.storage.init_files import read_init
        from cosim.run.build import load_init_for
        from cosim.studies.reproduce import with_inits

        files = {read_init(f).kind: Path(f).resolve() for f in inits}
        _init_kinds(files, kinds or [scen.controller.kind])
        scen = with_inits(scen, files)
        for kind, f in files.items():
            load_init_for(f, scen, kind)
    from cosim.config.unused import unused_settings, without_unused

    for _, line in unused_settings(scen):
        print(f"lbkan-fmu: warning: {scen.source}: {line}", file=sys.stderr)
    return without_unused(scen)


def check_inits(scen, kinds, seeds) -> None:
    """The init files of the networks run (``--init`` or ``[controller.<net>] init``) against the run.

    An ``--init`` file for a network not among ``kinds`` is an error (it would
    be ignored); a file whose search seed is one of the evaluation ``seeds``
    is refused (the search scenario must differ from every evaluated one).
    """
    for kind in registry.networks():
        path = getattr(scen.controller, kind).init
        if path and kind in kinds:
            # Only here: the search's module brings its compiled loops, which a run without init files never uses.
            from cosim.storage.init_files import read_init
            from cosim.studies.init_search import check_search_seed
            from lbkan_fmu.errors import ConfigError

            search_seed = read_init(path).search_seed
            try:
                check_search_seed(search_seed, seeds)
            except ConfigError as exc:
                raise usage_error(f"{path}: {exc}") from None


def _init_kinds(files: dict, kinds) -> None:
    for kind, path in files.items():
        if kinds is not None and kind not in kinds:
            raise usage_error(f"--init {path}: the file initialises {kind}, but the run's controllers are "
                         f"{', '.join(kinds)}")


def _progress_bar(label: str):
    """A tqdm bar with an ETA on a terminal; nothing when the output is not one."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = None

    def update(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, desc=label, unit="cand", leave=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return update


def _default_out(kind: str) -> Path:
    return Path("results") / f"{kind}-{time.strftime('%Y%m%d-%H%M%S')}"


def _run_isolated(scen, seed: int, out: Path) -> dict:
    """A run with an FMU (plant or controller) in a child process: a crash of the FMU cannot take this one down."""
    from cosim.run.isolate import run_one
    from cosim.run.runner import run_folder
    from lbkan_fmu.errors import ConfigError, RunError

    res = run_one(run_folder, (scen, seed, out))
    if res.status == "ok":
        return res.value
    if res.status == "error":
        raise (ConfigError if res.error_type == "config" else RunError)(res.message)
    if res.status == "crashed":
        from cosim.storage.chunks import recover
        from cosim.storage.names import TIMESERIES
        from cosim.storage.run_folder import write_summary

        message = f"the simulation process crashed ({res.signal_name}) {res.where}"
        kept = recover(out)          # every complete chunk the child had written
        write_summary(out, {"controller": scen.controller.kind, "seed": seed, "status": "failed", "message": message,
                            "t_end": res.t_reached, **kept})
        if kept["samples_kept"]:
            message += (f"; {kept['samples_kept']} samples up to t = {kept['t_last_good']:g} s kept in "
                        f"{out / TIMESERIES}")
        fmus = [f for is_fmu, f in ((scen.plant.kind == "fmu", scen.plant.fmu), (scen.plant.kind == "ssp", scen.plant.system_file),
                                    (registry.has_role(scen.controller.kind, registry.FMU), scen.controller.fmu))
                if is_fmu]
        raise RunError(f"{' or '.join(fmus)}: {message}; the FMU's log is in {out / 'fmu.log'}")
    raise RunError(res.message)


def cmd_run(args) -> int:
    from cosim.loop import stop

    with stop.handling():          # SIGINT/SIGTERM end the run at its next chunk: status interrupted
        return _run(args)


def _run(args) -> int:
    with collector_paused():
        from cosim.loop.master import Outcome
        from cosim.storage.names import number
        from cosim.run.runner import run_folder
    from cosim.loop import stop

    scen = load_scenario(args.scenario, args.duration, args.decimate, args.init or (), args.fmu_dir)
    seed = scen.run.seed if args.seed is None else args.seed
    check_inits(scen, [scen.controller.kind], [seed])
    scen = scen.replace(run__seed=seed)         # the resolved scenario.toml names the seed run
    out = checked_out(Path(args.out) if args.out else _default_out(f"run-seed{seed}"))
    from cosim.storage.folders import writing_run

    with writing_run(out, scen, seed, args.force, lambda note: print(f"lbkan-fmu: {note}", file=sys.stderr)):
        isolated = scen.plant.kind in ("fmu", "ssp") or registry.has_role(scen.controller.kind, registry.FMU)
        summary = _run_isolated(scen, seed, out) if isolated else run_folder(scen, seed, out)
    m = summary
    outcome = Outcome(m["steps"], m["t_end"], m["status"], m["message"])
    how = {"truncated": "reached the end time", "terminated": "ended by the plant", "failed": "FAILED",
           stop.INTERRUPTED: "INTERRUPTED"}
    plant = Path(scen.plant.fmu).name if scen.plant.kind == "fmu" else \
        Path(scen.plant.system_file).name if scen.plant.kind == "ssp" else scen.plant.kind
    print(f"{m['controller']} on {plant}, seed {seed}: {how[outcome.status]} after {m['steps']} steps "
          f"(t = {m['t_end']:g} s){': ' + outcome.message if outcome.message else ''}")
    # Significant digits (1e-05 is not 0.0000); n/a where the run has no error (no states) or no θ̂.
    sig = lambda key, defined=True: number(m[key], ".5g") if defined else "n/a"
    has_e, has_theta = scen.plant.n > 0, registry.estimates(scen.controller.kind)
    print(f"  rms_e     {sig('rms_e', has_e)}   (t >= {scen.run.steady_from:g} s: {sig('rms_e_ss', has_e)})")
    print(f"  rms_f     {sig('rms_f')}   (t >= {scen.run.steady_from:g} s: {sig('rms_f_ss')})")
    print(f"  |theta|   {sig('theta_norm_final', has_theta)} final, {sig('theta_norm_max', has_theta)} max "
          f"(bound {_theta_bound(scen.controller):g})")
    print(f"  speed     {number(m['steps_per_s'], ',.0f')} steps/s ({number(m['wall_s'], '.3f')} s)")
    if m.get("compiled"):
        print(f"  compile   compiled in {m['compile_s']:.0f} s, cached for next time (not in the speed)")
    print(f"  results   {out}/")
    if outcome.status == stop.INTERRUPTED:
        return stop.EXIT_INTERRUPTED
    return EXIT_RUN_FAILED if outcome.status == "failed" else EXIT_OK


def _theta_bound(controller) -> float:
    """The radius of the run's ‖θ̂‖ ball: its kind's own table's ``theta_bar`` (MRAC's), else ``[controller]``'s."""
    return getattr(getattr(controller, controller.kind, None), "theta_bar", controller.theta_bar)


def cmd_compare(args) -> int:
    from cosim.studies.compare import batch_kinds, compare, format_table
    from cosim.studies.sweep_cli import batch_bar, batch_options

    scen = load_scenario(args.scenario, args.duration, args.decimate, args.init or (), args.fmu_dir,
                         kinds=args.controllers or list(registry.defaults()))
    args.controllers = batch_kinds(scen, args.controllers, lambda text: print(f"lbkan-fmu: warning: {text}",
                                                                              file=sys.stderr))
    seed = scen.run.seed if args.seed is None else args.seed
    check_inits(scen, args.controllers, range(seed, seed + args.runs))
    out = checked_out(Path(args.out) if args.out else _default_out("compare"))
    options = batch_options(args)
    workers = options.workers
    result = compare(scen, args.controllers, args.runs, seed, workers, out, batch_bar("compare"), options)
    if result.interrupted:
        print(f"lbkan-fmu: interrupted: {len(result.runs)} runs done, kept in {out}/ (--resume continues)",
              file=sys.stderr)
        return 130
    print(f"{args.runs} runs (seeds {seed}..{seed + args.runs - 1}) x {len(args.controllers)} controllers, "
          f"{workers} workers, {result.wall_s:.1f} s")
    print(format_table(result, scen.run.steady_from))
    print(f"results   {out}/")
    return EXIT_RUN_FAILED if any(r["status"] == "failed" for r in result.runs) else EXIT_OK


def cmd_sweep(args) -> int:
    from cosim.studies.sweep_cli import run_sweep

    return run_sweep(args, load_scenario, Path(args.out) if args.out else _default_out("sweep"))


def cmd_init_search(args) -> int:
    import os

    from cosim.storage.init_files import save_init
    from cosim.studies.init_search import DEFAULT_SEARCH_SEED, format_summary, search

    from cosim.loop import stop
    from cosim.storage.names import check_out_file
    from cosim.studies.init_search import SearchInterrupted

    scen = load_scenario(args.scenario)
    out = check_out_file(Path(args.out) if args.out else Path("results") / f"init-{args.controller}.npz")
    seed = DEFAULT_SEARCH_SEED if args.seed is None else args.seed
    try:
        with stop.handling():       # SIGINT/SIGTERM: no new block starts, nothing is written, exit 130
            result = search(scen, args.controller, args.candidates, args.horizon, seed,
                            args.workers or os.cpu_count() or 1, _progress_bar(f"{args.controller} candidates"),
                            exact=args.exact, verify=args.verify)
    except SearchInterrupted as exc:
        print(f"lbkan-fmu: interrupted: {exc}", file=sys.stderr)
        return stop.EXIT_INTERRUPTED
    save_init(out, result)
    print(format_summary(result))
    print(f"  wrote     {out}  (use: lbkan-fmu run --init {out})")
    return EXIT_OK


def cmd_reproduce(args) -> int:
    import os

    from cosim.studies.reproduce import Settings, format_table, reproduce
    from cosim.studies.sweep_cli import batch_bar

    workers = args.workers or os.cpu_count() or 1
    settings = Settings.quick(workers) if args.quick else Settings(args.runs, args.candidates, args.horizon, workers)
    settings = settings.searching(args.exact, args.verify)
    out = checked_out(Path(args.out) if args.out else _default_out("reproduce"))
    start = time.perf_counter()
    phase = None if sys.stderr.isatty() else lambda line: print(f"lbkan-fmu: reproduce: {line}", file=sys.stderr)
    batch, rows, _ = reproduce(load_scenario(args.scenario), settings, out, batch_progress=batch_bar("reproduce"),
                               progress=lambda kind: _progress_bar(f"{kind} init-search"), force=args.force,
                               phase=phase, log=lambda text: print(text, flush=True))   # (interrupted: _main)
    print(format_table(rows, batch.improvement, settings, time.perf_counter() - start))
    for r in batch.runs:
        if r["status"] == "failed":
            print(f"failed: {r['controller']} seed {r['seed']}: {r['message']}")
    print(f"results   {out}/  (table1.md, table1.csv, summary.csv, runs/, init-*.npz)")
    return EXIT_RUN_FAILED if any(r["status"] == "failed" for r in batch.runs) else EXIT_OK


def cmd_fmu_export(args) -> int:
    from cosim.run.export_controller import export_controller

    if args.seed is not None and args.init:
        raise usage_error("--seed and --init are alternatives: θ̂(0) is either the seed's draw or the file's")
    scen = load_scenario(args.scenario)
    origin = f"init file {args.init}" if args.init else f"seed {scen.run.seed if args.seed is None else args.seed}"
    if args.ssp:
        from cosim.run.export_ssp import export_loop_ssp

        if args.fmi != 2:
            raise usage_error("--ssp writes FMI 2.0 components (what the SSP masters run): leave out --fmi 3")
        out = Path("loop.ssp" if args.out is None else args.out)      # "" stays "" (refused as a folder)
        path, spec = export_loop_ssp(scen, Path(args.ssp), out, args.controller, args.seed, args.init, args.cc)
        print(f"{spec.controller} (θ̂(0) of {origin}, step {spec.step:g} s), the reference and plant "
              f"{Path(args.ssp).name} -> {path}  [SSP 1.0, FMI 2.0 co-simulation]")
        return EXIT_OK
    out = Path("Controller.fmu" if args.out is None else args.out)
    path, spec = export_controller(scen, out, args.controller, args.seed, args.init, f"{args.fmi}.0", args.cc)
    print(f"{spec.controller} ({spec.network.num_params} parameters, θ̂(0) of {origin}, step {spec.step:g} s) "
          f"-> {path}  [FMI {spec.fmi_version} co-simulation, modelIdentifier {spec.name}]")
    return EXIT_OK


def build_parser():
    """The argument parser (:mod:`cosim.cli.parser`) dispatching to this module's commands."""
    from cosim.cli.parser import build_parser as build

    return build(sys.modules[__name__])


def main(argv=None) -> int:
    """The console script (``argv`` None: ``sys.argv``).

    Called in-process (``argv`` given), what :func:`collector_paused` froze is handed back to the
    collector at the end: the caller's objects alive then must stay collectable.
    """
    frozen = gc.get_freeze_count()
    try:
        code = _main(argv)
    except BrokenPipeError:
        code = stdout_closed()
    finally:
        if argv is not None and gc.get_freeze_count() > frozen:
            gc.unfreeze()
    if argv is None:
        exit_now(code)
    return code


def _main(argv) -> int:
    import logging

    from lbkan_fmu.errors import ConfigError, RunError

    # The library's warnings (θ̂(0) projected, the generic loop taken) as the CLI's own lines.
    logging.basicConfig(format="lbkan-fmu: %(levelname)s: %(message)s")
    logging.addLevelName(logging.WARNING, "warning")
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"lbkan-fmu: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except RunError as exc:
        print(f"lbkan-fmu: run failed: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt as exc:          # with a message: what was kept (reproduce)
        print(f"lbkan-fmu: interrupted{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return 130
