"""The ``lbkan-fmu`` console script.

Exit codes: 0 success; 2 usage or configuration error (a one-line message
naming the file, key or argument); 1 a run that failed (divergence, a plant
error or crash).  Heavy modules are imported inside the subcommands so that
``--help`` and start-up stay fast.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_RUN_FAILED, EXIT_CONFIG = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # argparse's own usage errors: one line, exit 2
        self.exit(EXIT_CONFIG, f"{self.prog}: error: {message}\n")


def _int_at_least(low: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_nonneg_int = _int_at_least(0, "an integer >= 0")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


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
    if duration is not None:
        scen = scen.replace(run__duration=duration)
    if decimate is not None:
        scen = scen.replace(run__record_every=decimate)
    if inits:
        from cosim.results.init_files import read_init
        from cosim.run.runner import load_init_for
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
    from cosim.results.init_files import read_init
    from cosim.run.runner import NETWORK_KINDS
    from cosim.studies.init_search import check_search_seed
    from lbkan_fmu.errors import ConfigError

    for kind in NETWORK_KINDS:
        path = getattr(scen.controller, kind).init
        if path and kind in kinds:
            search_seed = read_init(path).search_seed
            try:
                check_search_seed(search_seed, seeds)
            except ConfigError as exc:
                raise _usage(f"{path}: {exc}") from None


def _init_kinds(files: dict, kinds) -> None:
    for kind, path in files.items():
        if kinds is not None and kind not in kinds:
            raise _usage(f"--init {path}: the file initialises {kind}, but the run's controllers are "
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
        from cosim.results.run_folder import write_summary

        message = f"the simulation process crashed ({res.signal_name}) {res.where}"
        write_summary(out, {"controller": scen.controller.kind, "seed": seed, "status": "failed", "message": message,
                            "t_end": res.t_reached, "t_last_good": res.t_reached})   # what the parent knows
        fmus = [f for kind, f in ((scen.plant.kind, scen.plant.fmu), (scen.controller.kind, scen.controller.fmu))
                if kind == "fmu"]
        raise RunError(f"{' or '.join(fmus)}: {message}; the FMU's log is in {out / 'fmu.log'}")
    raise RunError(res.message)


def cmd_run(args) -> int:
    from cosim.loop import stop

    with stop.handling():          # SIGINT/SIGTERM end the run at its next chunk: status interrupted
        return _run(args)


def _run(args) -> int:
    from cosim.loop import stop
    from cosim.loop.master import Outcome
    from cosim.results.names import number
    from cosim.run.runner import run_folder

    scen = load_scenario(args.scenario, args.duration, args.decimate, args.init or (), args.fmu_dir)
    seed = scen.run.seed if args.seed is None else args.seed
    check_inits(scen, [scen.controller.kind], [seed])
    out = _checked_out(Path(args.out) if args.out else _default_out(f"run-seed{seed}"))
    isolated = scen.plant.kind == "fmu" or scen.controller.kind == "fmu"
    summary = _run_isolated(scen, seed, out) if isolated else run_folder(scen, seed, out)
    m = summary
    outcome = Outcome(m["steps"], m["t_end"], m["status"], m["message"])
    how = {"truncated": "reached the end time", "terminated": "ended by the plant", "failed": "FAILED",
           stop.INTERRUPTED: "INTERRUPTED"}
    plant = Path(scen.plant.fmu).name if scen.plant.kind == "fmu" else scen.plant.kind
    print(f"{m['controller']} on {plant}, seed {seed}: {how[outcome.status]} after {m['steps']} steps "
          f"(t = {m['t_end']:g} s){': ' + outcome.message if outcome.message else ''}")
    print(f"  rms_e     {number(m['rms_e'])}   (t >= {scen.run.steady_from:g} s: {number(m['rms_e_ss'])})")
    print(f"  rms_f     {number(m['rms_f'])}   (t >= {scen.run.steady_from:g} s: {number(m['rms_f_ss'])})")
    print(f"  |theta|   {number(m['theta_norm_final'])} final, {number(m['theta_norm_max'])} max "
          f"(bound {scen.controller.theta_bar:g})")
    print(f"  speed     {number(m['steps_per_s'], ',.0f')} steps/s ({number(m['wall_s'], '.3f')} s)")
    if m.get("compiled"):
        print(f"  compile   compiled in {m['compile_s']:.0f} s, cached for next time (not in the speed)")
    print(f"  results   {out}/")
    if outcome.status == stop.INTERRUPTED:
        return stop.EXIT_INTERRUPTED
    return EXIT_RUN_FAILED if outcome.status == "failed" else EXIT_OK


def _controller_list(text: str) -> list[str]:
    from cosim.config.scenario import CONTROLLER_KINDS

    kinds = [k.strip() for k in text.split(",") if k.strip()]
    for k in kinds:
        if k not in CONTROLLER_KINDS:
            raise argparse.ArgumentTypeError(f"unknown controller {k!r}; valid: {', '.join(CONTROLLER_KINDS)}")
    if not kinds or len(set(kinds)) != len(kinds):
        raise argparse.ArgumentTypeError(f"expected distinct names from {', '.join(CONTROLLER_KINDS)}, got {text!r}")
    return kinds


def cmd_compare(args) -> int:
    from cosim.studies.compare import compare, format_table
    from cosim.studies.sweep_cli import batch_bar, batch_options

    scen = load_scenario(args.scenario, args.duration, args.decimate, args.init or (), args.fmu_dir,
                         kinds=args.controllers)
    seed = scen.run.seed if args.seed is None else args.seed
    check_inits(scen, args.controllers, range(seed, seed + args.runs))
    out = _checked_out(Path(args.out) if args.out else _default_out("compare"))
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

    from cosim.results.init_files import save_init
    from cosim.studies.init_search import DEFAULT_SEARCH_SEED, format_summary, search

    from cosim.loop import stop
    from cosim.results.names import check_out_file
    from cosim.studies.init_search import SearchInterrupted

    scen = load_scenario(args.scenario)
    out = check_out_file(Path(args.out) if args.out else Path("results") / f"init-{args.controller}.npz")
    seed = DEFAULT_SEARCH_SEED if args.seed is None else args.seed
    try:
        with stop.handling():       # SIGINT/SIGTERM: no new block starts, nothing is written, exit 130
            result = search(scen, args.controller, args.candidates, args.horizon, seed,
                            args.workers or os.cpu_count() or 1, _progress_bar(f"{args.controller} candidates"))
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
    out = _checked_out(Path(args.out) if args.out else _default_out("reproduce"))
    start = time.perf_counter()
    batch, rows, _ = reproduce(load_scenario(args.scenario), settings, out,
                               progress=lambda kind: _progress_bar(f"{kind} init-search"),
                               batch_progress=batch_bar("reproduce"))
    print(format_table(rows, batch.improvement, settings, time.perf_counter() - start))
    for r in batch.runs:
        if r["status"] == "failed":
            print(f"failed: {r['controller']} seed {r['seed']}: {r['message']}")
    print(f"results   {out}/  (table1.md, table1.csv, summary.csv, runs/, init-*.npz)")
    return EXIT_RUN_FAILED if any(r["status"] == "failed" for r in batch.runs) else EXIT_OK


def cmd_fmu_build(args) -> int:
    from fmus import FMU_NAMES, build_all, build_fmu

    out = _checked_out(Path(args.out))
    names = args.names or list(FMU_NAMES)
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise _usage(f"unknown FMU {unknown[0]!r}; the project's FMUs are: {', '.join(FMU_NAMES)}")
    try:
        built = build_all(out, cc=args.cc, force=args.force) if not args.names else \
            {n: build_fmu(n, out, cc=args.cc, force=args.force) for n in names}
    except FileNotFoundError as exc:
        raise _usage(str(exc)) from None
    except RuntimeError as exc:            # the compiler failed: its output follows the first line
        print(f"lbkan-fmu: FMU build failed: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    for name, path in built.items():
        print(f"{name:18s} {path}")
    return EXIT_OK


def cmd_fmu_export(args) -> int:
    from cosim.run.export import export_controller

    if args.seed is not None and args.init:
        raise _usage("--seed and --init are alternatives: θ̂(0) is either the seed's draw or the file's")
    scen = load_scenario(args.scenario)
    path, spec = export_controller(scen, Path(args.out), args.controller, args.seed, args.init,
                                   f"{args.fmi}.0", args.cc)
    origin = f"init file {args.init}" if args.init else f"seed {scen.run.seed if args.seed is None else args.seed}"
    print(f"{spec.controller} ({spec.network.num_params} parameters, θ̂(0) of {origin}, step {spec.step:g} s) "
          f"-> {path}  [FMI {spec.fmi_version} co-simulation, modelIdentifier {spec.name}]")
    return EXIT_OK


def cmd_plot(args) -> int:
    from cosim.analysis.plots import plot_folder

    for path in plot_folder(Path(args.dir), _checked_out(Path(args.out)) if args.out else None):
        print(path)
    return EXIT_OK


def cmd_explain(args) -> int:
    from cosim.analysis.explain import explain_folder, format_explanation, write_explanation

    out = _checked_out(Path(args.out)) if args.out else Path(args.dir)
    result = explain_folder(Path(args.dir), r2_threshold=args.r2, prune=args.prune)
    print(format_explanation(result))
    for path in write_explanation(result, out):
        print(f"wrote {path}")
    return EXIT_OK


def cmd_fmu_info(args) -> int:
    from plants.fmu.description import fmu_info, format_fmu_info

    print(format_fmu_info(fmu_info(args.file)))
    return EXIT_OK


def _checked_out(folder: Path) -> Path:
    """An output folder checked (created, writable) before any work: an existing file is a one-line error."""
    from cosim.results.names import check_out_dir

    return check_out_dir(folder)


def _usage(message: str):
    from cosim.errors import UsageError

    return UsageError(message)


def _scenario_arguments(parser, seed_help: str) -> None:
    """SCENARIO and the overrides ``run`` and ``compare`` share."""
    parser.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded paper scenario)")
    parser.add_argument("--seed", type=_nonneg_int, help=seed_help)
    parser.add_argument("--duration", type=_positive_float, metavar="S", help="override [run] duration (s; default: the scenario's)")
    parser.add_argument("--decimate", type=_positive_int, metavar="N", help="keep every N-th sample in timeseries.npz (default: [run] record_every)")
    parser.add_argument("--init", action="append", metavar="FILE.npz",
                        help="start a network's θ̂(0) from an init-search file (repeat for several networks; "
                        "default: none, the seed's draw)")
    parser.add_argument("--fmu-dir", metavar="DIR", help="folder a relative [plant] fmu names a file in "
                        "(default: $LBKAN_FMU_DIR, else the scenario's folder)")


def _search_arguments(parser) -> None:
    """The Monte Carlo search's size and parallelism, shared by init-search and reproduce."""
    parser.add_argument("--candidates", type=_positive_int, default=1000, metavar="N", help="(default 1000)")
    parser.add_argument("--horizon", type=_positive_float, default=60.0, metavar="S",
                        help="seconds each candidate is scored over (default 60)")
    parser.add_argument("--workers", type=_positive_int, metavar="W", help="(default: the number of CPUs)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="lbkan-fmu", description="Lyapunov-based KAN adaptive control in fixed-step co-simulation.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run one seeded scenario and write its results",
                         description="Run one scenario (default: the paper's) with one seed; write summary.json, "
                                     "timeseries.npz and the resolved scenario.toml to --out.")
    _scenario_arguments(run, "the run's seed (default: [run] seed of the scenario)")
    run.add_argument("--out", metavar="DIR", help="output folder (default: results/run-seedN-<time>)")
    run.set_defaults(func=cmd_run)

    cmp_ = sub.add_parser("compare", help="run several controllers on the same seeded scenarios",
                          description="Run every controller on the same N seeded scenarios (same x(0) and "
                                      "trajectory per seed), spread over processes; print mean ± std per "
                                      "controller and write summary.csv, summary.json and one folder per run.")
    _scenario_arguments(cmp_, "first seed (default: [run] seed)")
    cmp_.add_argument("--runs", type=_positive_int, default=20, metavar="N", help="number of seeds (default 20)")
    cmp_.add_argument("--controllers", type=_controller_list, default=["lbkan", "lbdnn", "lblstm", "lqr"],
                      metavar="A,B,..", help="controllers, the first compared with the others "
                                             "(default lbkan,lbdnn,lblstm,lqr)")
    from cosim.studies.sweep_cli import add_batch_arguments, add_sweep_parser

    add_batch_arguments(cmp_, _positive_int, _positive_float)
    cmp_.add_argument("--out", metavar="DIR", help="output folder (default: results/compare-<time>)")
    cmp_.set_defaults(func=cmd_compare)

    add_sweep_parser(sub, _scenario_arguments, _controller_list, _positive_int, _positive_float, cmd_sweep)

    ins = sub.add_parser("init-search", help="Monte Carlo initialisation: the best of many random θ̂(0)",
                         description="Score candidates θ̂(0) ~ U(init_low, init_high) by J = ∫ ||f(x) - phi_hat||² "
                                     "dt over the horizon of the closed loop on one search scenario (its own "
                                     "seed); write the best θ̂(0) for run/compare --init.")
    ins.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded paper scenario)")
    ins.add_argument("--controller", required=True, choices=("lbkan", "lbdnn", "lblstm"))
    _search_arguments(ins)
    ins.add_argument("--seed", type=_nonneg_int, help="search seed (default 1000000, never an evaluation seed)")
    ins.add_argument("--out", metavar="FILE.npz", help="output file (default: results/init-<controller>.npz)")
    ins.set_defaults(func=cmd_init_search)

    rep = sub.add_parser("reproduce", help="the paper's Table I: a search per network, then the comparison",
                         description="For Lb-KAN, Lb-DNN and Lb-LSTM: the best of --candidates θ̂(0) on the search "
                                     "seed, then --runs evaluation runs of the three from those; prints our "
                                     "Table I beside the paper's and writes table1.md, table1.csv and what "
                                     "compare writes.")
    rep.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded paper scenario)")
    rep.add_argument("--runs", type=_positive_int, default=20, metavar="N", help="evaluation seeds (default 20)")
    _search_arguments(rep)
    rep.add_argument("--quick", action="store_true", help="50 candidates, 10-s horizon, 3 runs: under a minute")
    rep.add_argument("--out", metavar="DIR", help="output folder (default: results/reproduce-<time>)")
    rep.set_defaults(func=cmd_reproduce)

    plot = sub.add_parser("plot", help="draw a run or a batch: errors, states, inputs, the KAN's decomposition",
                          description="Draw PNGs for a run folder (run) or a batch folder (compare, reproduce): "
                                      "||e(t)||, ||f(x) - phi_hat(t)||, states against references, u(t), and "
                                      "for Lb-KAN the learned edge functions (the paper's Fig. 4).")
    plot.add_argument("dir", help="a folder written by run, compare or reproduce")
    plot.add_argument("--out", metavar="OUTDIR", help="where to write the PNGs (default: DIR/plots)")
    plot.set_defaults(func=cmd_plot)

    expl = sub.add_parser("explain", help="fit symbolic formulas to a Lb-KAN run's learned edges",
                          description="Fit a*g(b*x + c) + d to every edge of a Lb-KAN run for a small library of "
                                      "g, rank the edges, assemble a compact formula per output and report its "
                                      "error against the learned phi_hat and the true f; writes explain.json and "
                                      "explain.md.")
    expl.add_argument("dir", help="a Lb-KAN run folder (e.g. DIR/runs/lbkan/seed0 of a compare)")
    expl.add_argument("--r2", type=float, default=0.99, help="R^2 an edge fit must reach to enter the formula (default 0.99)")
    expl.add_argument("--prune", type=float, default=0.02,
                      help="edges below this fraction of their layer's largest magnitude become constants "
                           "(default 0.02)")
    expl.add_argument("--out", metavar="OUTDIR", help="where to write explain.json/.md (default: DIR)")
    expl.set_defaults(func=cmd_explain)

    fmu = sub.add_parser("fmu", help="build and inspect FMUs", description="Build the project's FMUs; inspect FMUs.")
    fsub = fmu.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    build = fsub.add_parser("build", help="compile the project's plant FMUs with the system C compiler",
                            description="Compile the project's FMUs (C sources shipped in the package, FMI headers "
                                        "from fmpy) with the system C compiler and zip them into DIR.")
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--out", metavar="DIR", default="fmus-build", help="output folder (default: ./fmus-build)")
    build.add_argument("--cc", help="C compiler command (default: $CC, else cc/gcc/clang)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.set_defaults(func=cmd_fmu_build)
    exp = fsub.add_parser("export", help="export a Lyapunov-based controller as a co-simulation FMU (generated C)",
                          description="Generate C for the scenario's controller (network, gains, θ̂(0) of the seed "
                                      "or the init file, the law and its update) and build a co-simulation FMU with "
                                      "the system C compiler; its sources/ and build.sh rebuild it elsewhere.")
    exp.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded paper scenario)")
    exp.add_argument("--controller", choices=("lbkan", "lbdnn", "lblstm"),
                     help="which controller (default: [controller] kind)")
    exp.add_argument("--seed", type=_nonneg_int, help="θ̂(0) is this run seed's draw (default: [run] seed)")
    exp.add_argument("--init", metavar="FILE.npz", help="θ̂(0) from an init-search file instead (default: none)")
    exp.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    exp.add_argument("--out", metavar="FILE.fmu", default="Controller.fmu", help="(default: ./Controller.fmu)")
    exp.add_argument("--cc", help="C compiler command (default: $CC, else cc/gcc/clang)")
    exp.set_defaults(func=cmd_fmu_export)
    info = fsub.add_parser("info", help="describe an FMU: version, interfaces, platforms, capabilities, variables",
                           description="Print an FMU's FMI version, co-simulation / model exchange, model "
                                       "identifiers, platforms with binaries, capability flags and variables.")
    info.add_argument("file", help="the .fmu file")
    info.set_defaults(func=cmd_fmu_info)
    return ap


def main(argv=None) -> int:
    """The console script (``argv`` None: ``sys.argv``)."""
    code = _main(argv)
    if code == 130 and argv is None:
        # Stopped by the user: what was done is on disk; skip the interpreter's
        # teardown (freeing numba's modules takes 0.3-0.7 s), so that the
        # process ends within the promised second of the signal.
        import logging
        import os

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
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
    except KeyboardInterrupt:
        print("lbkan-fmu: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
