"""The ``lbkan-fmu`` argument parser: subcommands, options, their types and defaults.

Kept apart from the commands (:mod:`cosim.cli`); :func:`build_parser` is
handed the module holding the ``cmd_*`` functions.  Every option with a
default says it in its help (``tests/test_bad_input.py`` checks).
"""

from __future__ import annotations

import argparse

from lbkan_fmu import registry

#: Exit codes: success; a run failed (or its results could not all be written); usage or configuration.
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


def _controller_list(text: str) -> list[str]:
    kinds, valid = [k.strip() for k in text.split(",") if k.strip()], ", ".join(registry.names())
    for k in kinds:
        if registry.get(k) is None:
            raise argparse.ArgumentTypeError(f"unknown controller {k!r}; valid: {valid}")
    if not kinds or len(set(kinds)) != len(kinds):
        raise argparse.ArgumentTypeError(f"expected distinct names from {valid}, got {text!r}")
    return kinds


#: Each subcommand's one-line help and its description (``--help``), by name.
_ABOUT = {
    "run": ("run one seeded scenario and write its results",
             "Run one scenario (default: the paper's) with one seed; write summary.json, "
             "timeseries.npz and the resolved scenario.toml to --out."),
    "compare": ("run several controllers on the same seeded scenarios",
             "Run every controller on the same N seeded scenarios (same x(0) and trajectory per "
             "seed), spread over processes; print mean ± std per controller and write summary.csv,"
             " summary.json and one folder per run."),
    "init-search": ("Monte Carlo initialisation: the best of many random θ̂(0)",
             "Score candidates θ̂(0) ~ U(init_low, init_high) by J = ∫ ||f(x) - phi_hat||² dt over "
             "the horizon of the closed loop on one search scenario (its own seed); write the best "
             "θ̂(0) for run/compare --init."),
    "reproduce": ("the paper's Table I: a search per network, then the comparison",
             "For Lb-KAN, Lb-DNN and Lb-LSTM: the best of --candidates θ̂(0) on the search seed, "
             "then --runs evaluation runs of the three from those; prints our Table I beside the "
             "paper's and writes table1.md, table1.csv and what compare writes."),
    "plot": ("draw a run or a batch: errors, states, inputs, the KAN's decomposition",
             "Draw PNGs for a run folder (run) or a batch folder (compare, reproduce): ||e(t)||, "
             "||f(x) - phi_hat(t)||, states against references, u(t), and for Lb-KAN the learned "
             "edge functions (the paper's Fig. 4)."),
    "explain": ("fit symbolic formulas to a Lb-KAN run's learned edges",
             "Fit a*g(b*x + c) + d to every edge of a Lb-KAN run for a small library of g, rank "
             "the edges, assemble a compact formula per output and report its error against the "
             "learned phi_hat and the true f; writes explain.json and explain.md."),
    "build": ("compile the project's plant FMUs with the system C compiler",
             "Compile the project's FMUs (C sources shipped in the package, FMI headers from "
             "fmpy) with the system C compiler and zip them into DIR."),
    "export": ("export a Lyapunov-based controller as a co-simulation FMU (generated C)",
             "Generate C for the scenario's controller (network, gains, θ̂(0) of the seed or the "
             "init file, the law and its update) and build a co-simulation FMU with the system C "
             "compiler; its sources/ and build.sh rebuild it elsewhere."),
    "info": ("describe an FMU: version, interfaces, platforms, capabilities, variables",
             "Print an FMU's FMI version, co-simulation / model exchange, model identifiers, "
             "platforms with binaries, capability flags and variables."),
}


def _scenario_positional(parser) -> None:
    """The optional SCENARIO every scenario-driven command takes."""
    parser.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded paper scenario)")


def _command(sub, name: str, func, scenario: bool = False):
    """A subcommand ``name`` running ``func(args)`` (texts from :data:`_ABOUT`), SCENARIO first if ``scenario``."""
    help, description = _ABOUT[name]
    parser = sub.add_parser(name, help=help, description=description)
    parser.set_defaults(func=func)
    if scenario:
        _scenario_positional(parser)
    return parser


def _scenario_arguments(parser, seed_help: str) -> None:
    """SCENARIO and the overrides ``run`` and ``compare`` share."""
    _scenario_positional(parser)
    parser.add_argument("--seed", type=_nonneg_int, help=seed_help)
    parser.add_argument("--duration", type=_positive_float, metavar="S",
                        help="override [run] duration (s; default: the scenario's)")
    parser.add_argument("--decimate", type=_positive_int, metavar="N",
                        help="keep every N-th sample in timeseries.npz (default: [run] record_every)")
    parser.add_argument("--init", action="append", metavar="FILE.npz",
                        help="start a network's θ̂(0) from an init-search file (repeat for several networks; "
                        "default: none, the seed's draw)")
    parser.add_argument("--fmu-dir", metavar="DIR", help="folder a relative [plant] fmu names a file in "
                        "(default: $LBKAN_FMU_DIR, else the scenario's folder)")


def _outputs(parser, metavar: str, out_help: str, force_help: str | None = None, default: str | None = None) -> None:
    """``--out`` (its metavar, help and default) and, with ``force_help``, ``--force``."""
    parser.add_argument("--out", metavar=metavar, default=default, help=out_help)
    if force_help:
        parser.add_argument("--force", action="store_true", help=force_help)


def _search_arguments(parser) -> None:
    """The Monte Carlo search's size, parallelism and screening, shared by init-search and reproduce."""
    parser.add_argument("--candidates", type=_positive_int, default=1000, metavar="N", help="(default 1000)")
    parser.add_argument("--horizon", type=_positive_float, default=60.0, metavar="S",
                        help="seconds each candidate is scored over (default 60)")
    parser.add_argument("--workers", type=_positive_int, metavar="W", help="(default: the number of CPUs)")
    parser.add_argument("--exact", action="store_true",
                        help="score every candidate with the exact loop (default: the built-in plant's search screens "
                             "with vectorised math and re-scores the best exactly)")
    parser.add_argument("--verify", type=_positive_int, default=16, metavar="K",
                        help="after screening, re-score at least the K best exactly (default 16)")


def build_parser(commands) -> argparse.ArgumentParser:
    """The argument parser; ``commands`` holds the ``cmd_*`` functions (:mod:`cosim.cli`)."""
    ap = _Parser(prog="lbkan-fmu", description="Lyapunov-based KAN adaptive control in fixed-step co-simulation.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = _command(sub, "run", commands.cmd_run)
    _scenario_arguments(run, "the run's seed (default: [run] seed of the scenario)")
    _outputs(run, "DIR", "output folder (default: results/run-seedN-<time>)",
             "replace the results of another run, sweep or batch in --out (default: refused; a repeat of the same "
             "run replaces its folder)")

    cmp_ = _command(sub, "compare", commands.cmd_compare)
    _scenario_arguments(cmp_, "first seed (default: [run] seed)")
    cmp_.add_argument("--runs", type=_positive_int, default=20, metavar="N", help="number of seeds (default 20)")
    cmp_.add_argument("--controllers", type=_controller_list, metavar="A,B,..",
                      help=f"controllers ({','.join(registry.names())}), the first compared with the others "
                           f"(default {','.join(registry.defaults())}; fmu, the scenario's controller FMU, when its "
                           "[controller] kind is fmu)")
    from cosim.studies.sweep_cli import add_batch_arguments, add_sweep_parser

    add_batch_arguments(cmp_, _positive_int, _positive_float)
    _outputs(cmp_, "DIR", "output folder (default: results/compare-<time>)")

    add_sweep_parser(sub, _scenario_arguments, _controller_list, _positive_int, _positive_float, commands.cmd_sweep)

    ins = _command(sub, "init-search", commands.cmd_init_search, scenario=True)
    ins.add_argument("--controller", required=True, choices=registry.networks())
    _search_arguments(ins)
    ins.add_argument("--seed", type=_nonneg_int, help="search seed (default 1000000, never an evaluation seed)")
    _outputs(ins, "FILE.npz", "output file (default: results/init-<controller>.npz)")

    rep = _command(sub, "reproduce", commands.cmd_reproduce, scenario=True)
    rep.add_argument("--runs", type=_positive_int, default=20, metavar="N", help="evaluation seeds (default 20)")
    _search_arguments(rep)
    rep.add_argument("--quick", action="store_true", help="50 candidates, 10-s horizon, 3 runs: under a minute")
    _outputs(rep, "DIR", "output folder (default: results/reproduce-<time>)",
             "replace the results an --out folder holds (default: refused)")

    plot = _command(sub, "plot", commands.cmd_plot)
    plot.add_argument("dir", help="a folder written by run, compare or reproduce")
    _outputs(plot, "OUTDIR", "where to write the PNGs (default: DIR/plots)")

    expl = _command(sub, "explain", commands.cmd_explain)
    expl.add_argument("dir", help="a Lb-KAN run folder (e.g. DIR/runs/lbkan/seed0 of a compare)")
    expl.add_argument("--r2", type=float, default=0.99,
                      help="R^2 an edge fit must reach to enter the formula (default 0.99)")
    expl.add_argument("--prune", type=float, default=0.02,
                      help="edges below this fraction of their layer's largest magnitude become constants "
                           "(default 0.02)")
    _outputs(expl, "OUTDIR", "where to write explain.json/.md (default: DIR)")

    fmu = sub.add_parser("fmu", help="build and inspect FMUs", description="Build the project's FMUs; inspect FMUs.")
    fsub = fmu.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    build = _command(fsub, "build", commands.cmd_fmu_build)
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--out", metavar="DIR", default="fmus-build", help="output folder (default: ./fmus-build)")
    build.add_argument("--cc", help="C compiler command (default: $CC, else cc/gcc/clang)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    exp = _command(fsub, "export", commands.cmd_fmu_export, scenario=True)
    exp.add_argument("--controller", choices=registry.exportable(),
                     help="which controller (default: [controller] kind)")
    exp.add_argument("--seed", type=_nonneg_int, help="θ̂(0) is this run seed's draw (default: [run] seed)")
    exp.add_argument("--init", metavar="FILE.npz", help="θ̂(0) from an init-search file instead (default: none)")
    exp.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    exp.add_argument("--ssp", metavar="PLANT", help="write the closed loop as an SSP instead: the controller, "
                     "the reference as a component and this plant (a .fmu, or a .ssp/.ssd system as a "
                     "sub-system), wired as [plant] names it (FMI 2.0; default: none, the controller FMU alone)")
    exp.add_argument("--out", metavar="FILE.fmu", help="(default: ./Controller.fmu, with --ssp ./loop.ssp)")
    exp.add_argument("--cc", help="C compiler command (default: $CC, else cc/gcc/clang)")
    info = _command(fsub, "info", commands.cmd_fmu_info)
    info.add_argument("file", help="the .fmu file (or an SSP system: .ssp, .ssd)")
    return ap
