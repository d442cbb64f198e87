"""The commands on folders and FMU files: ``plot``, ``explain``, ``fmu build``, ``fmu info``.

Part of the console script (:mod:`cosim.cli`, which re-exports them and
dispatches to them); none of them loads a scenario.  Heavy
modules are imported inside the commands, as there.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cosim.cli.parser import EXIT_OK, EXIT_RUN_FAILED


def checked_out(folder: Path) -> Path:
    """An output folder checked (created, writable) before any work: an existing file is a one-line error."""
    from cosim.storage.names import check_out_dir

    return check_out_dir(folder)


def usage_error(message: str):
    """The :class:`~cosim.errors.UsageError` (exit 2, one line) of ``message``."""
    from cosim.errors import UsageError

    return UsageError(message)



def cmd_fmu_build(args) -> int:
    from fmus import FMU_NAMES, build_all, build_fmu

    out = checked_out(Path(args.out))
    names = args.names or list(FMU_NAMES)
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise usage_error(f"unknown FMU {unknown[0]!r}; the project's FMUs are: {', '.join(FMU_NAMES)}")
    try:
        built = build_all(out, cc=args.cc, force=args.force) if not args.names else \
            {n: build_fmu(n, out, cc=args.cc, force=args.force) for n in names}
    except FileNotFoundError as exc:
        raise usage_error(str(exc)) from None
    except RuntimeError as exc:            # the compiler failed: its output follows the first line
        print(f"lbkan-fmu: FMU build failed: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    from fmus.systems import write_systems

    for name, path in {**built, **write_systems(out, built)}.items():
        print(f"{name:18s} {path}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from cosim.analysis.plots import plot_folder

    for path in plot_folder(Path(args.dir), checked_out(Path(args.out)) if args.out else None):
        print(path)
    return EXIT_OK


def cmd_explain(args) -> int:
    from cosim.analysis.explain import explain_folder, format_explanation, write_explanation

    out = checked_out(Path(args.out)) if args.out else Path(args.dir)
    result = explain_folder(Path(args.dir), r2_threshold=args.r2, prune=args.prune)
    print(format_explanation(result))
    for path in write_explanation(result, out):
        print(f"wrote {path}")
    return EXIT_OK


def cmd_fmu_info(args) -> int:
    from plants.fmu.description import fmu_info, format_fmu_info

    if Path(args.file).suffix.lower() in (".ssp", ".ssd"):    # an SSP system of FMUs
        from plants.ssp.info import format_system_info, system_info

        print(format_system_info(system_info(args.file)))
        return EXIT_OK
    print(format_fmu_info(fmu_info(args.file)))
    return EXIT_OK
