"""A run's plant from its ``[plant]`` table: the built-in plant or a checked FMU, and x(0).

:func:`build_plant` gives the plant's bad input its one-line errors (a project
FMU not built yet names the command that builds it); :func:`initial_state`
decides between the x(0) given, drawn, or the FMU's own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.errors import ConfigError


def build_plant(cfg: sc.PlantConfig, t0: float = 0.0, log_file=None, source: str = "", disturbance=None):
    """The plant the scenario names; an FMU is checked and instantiated here (one-line errors for bad input;
    ``source``: the scenario file, named in the error of a project FMU not built yet).  ``disturbance``
    (:class:`plants.disturbance.DisturbanceParams`): a built-in plant's d(t), default the paper's from
    ``d_amp``, ``d_freq`` (an FMU's is injected by the loop)."""
    d_amp, d_freq, disturbance = _paper_numbers(cfg, disturbance)
    if cfg.kind == "four_state":
        from plants.four_state import FourStatePlant

        return FourStatePlant(integrator=cfg.integrator, n_substeps=cfg.n_substeps, d_amp=d_amp,
                              d_freq=d_freq, disturbance=disturbance)
    if cfg.kind == "linear":
        from plants.linear import LinearPlant

        return LinearPlant(cfg.a, cfg.b, integrator=cfg.integrator, n_substeps=cfg.n_substeps, d_amp=d_amp,
                           d_freq=d_freq, disturbance=disturbance)
    if cfg.kind == "arm":
        from plants.arm import ArmPlant

        return ArmPlant(cfg.arm.params(), integrator=cfg.integrator, n_substeps=cfg.n_substeps, d_amp=d_amp,
                        d_freq=d_freq, disturbance=disturbance)
    from plants.fmu.archive import ArchiveLimits
    from plants.fmu.plant import FMUPlant, FMUPlantOptions

    if cfg.kind == "ssp":
        return _ssp_plant(cfg, t0, log_file, source)
    try:
        _check_fmu_built(cfg.fmu)
    except ConfigError as exc:
        raise ConfigError(f"{source}: plant.fmu: {exc}" if source else str(exc)) from None

    limits = ArchiveLimits(max_total_bytes=int(cfg.max_archive_mib * 2**20), max_members=cfg.max_archive_members)
    if log_file is not None:
        _fmu_output_to(log_file)
    options = FMUPlantOptions(kind=cfg.interface, start_values=cfg.start_values, integrator=cfg.integrator,
                              n_substeps=cfg.n_substeps, log_file=log_file, limits=limits, t0=t0,
                              observe=cfg.observe, x0_parameters=cfg.x0_parameters,
                              event_tolerance=cfg.event_tolerance, state_scale=cfg.state_scale,
                              state_offset=cfg.state_offset)
    return FMUPlant(cfg.fmu, cfg.inputs, cfg.measured, cfg.drift or None, options)


def _ssp_plant(cfg: sc.PlantConfig, t0: float, log_file, source: str):
    """``kind = "ssp"``: the system's plant (:class:`plants.ssp.system.SSPPlant`), its errors naming the scenario."""
    from plants.fmu.archive import ArchiveLimits
    from plants.ssp.system import SSPOptions, SSPPlant

    limits = ArchiveLimits(max_total_bytes=int(cfg.max_archive_mib * 2**20), max_members=cfg.max_archive_members)
    if log_file is not None:
        _fmu_output_to(log_file)
    options = SSPOptions(coupling=cfg.coupling, override=cfg.override, no_feedthrough=cfg.no_feedthrough,
                         observe=cfg.observe, start_values=cfg.start_values, integrator=cfg.integrator,
                         n_substeps=cfg.n_substeps, t0=t0, limits=limits)
    try:
        return SSPPlant(cfg.system_file, cfg.inputs, cfg.states, cfg.drift or None, options)
    except ConfigError as exc:
        key = "plant.ssp" if cfg.ssp else "plant.ssd"
        raise ConfigError(f"{source}: {key}: {exc}" if source else str(exc)) from None


def _paper_numbers(cfg, dist):
    """``(d_amp, d_freq, dist)``: a ``paper`` disturbance as the plant's two numbers (its scalar path, the
    numbers the paper runs always had) and ``dist`` None; any other kind as it is."""
    from plants.disturbance import PAPER

    if dist is None:
        return cfg.d_amp, cfg.d_freq, None
    if dist.kind == PAPER:
        return float(dist.amp[0]), float(dist.freq[0]), None
    return cfg.d_amp, cfg.d_freq, dist


def check_fmu_files(scen: sc.Scenario, fmu_dir=None) -> None:
    """Every FMU file the scenario names exists; else a one-line error naming the scenario file, the key
    and where a relative path was looked for (``fmu_dir``: ``--fmu-dir`` or ``$LBKAN_FMU_DIR``, if given).

    Called as a scenario is loaded (``cosim.cli.load_scenario``), before any output folder is made.
    """
    for key, kind, name in (("plant.fmu", scen.plant.kind, scen.plant.fmu),
                            ("controller.fmu", scen.controller.kind, scen.controller.fmu)):
        if kind != "fmu" or not name or Path(name).exists():
            continue
        if Path(name).stem in _project_fmus():
            continue    # said with the command that builds it as the plant is built (after the --out checks)
        where = f"{scen.source}: {key}: "
        raise ConfigError(where + f"FMU file {name} does not exist" + _where_looked(scen, key, name, fmu_dir))
    if scen.plant.kind == "ssp" and not Path(scen.plant.system_file).exists():
        _missing_system(scen, scen.plant.system_file, fmu_dir)


def _missing_system(scen: sc.Scenario, name: str, fmu_dir) -> None:
    """A missing ``.ssp`` / ``.ssd``: one line; the project's own (``fmu build`` writes it) names the command."""
    from fmus.systems import ACTUATOR_SSD

    key = "plant.ssp" if scen.plant.ssp else "plant.ssd"
    how = (f"; it is written by `lbkan-fmu fmu build --out {Path(name).parent} actuator_fmi2 four_state_fmi2`"
           if Path(name).name == ACTUATOR_SSD else _where_looked(scen, "plant.fmu", name, fmu_dir))
    raise ConfigError(f"{scen.source}: {key}: SSP file {name} does not exist{how}")


def _where_looked(scen: sc.Scenario, key: str, name: str, fmu_dir) -> str:
    path, source = Path(name), Path(scen.source)
    if key == "plant.fmu" and fmu_dir is not None and Path(fmu_dir).resolve() in path.parents:
        return f" (looked for in the FMU folder {fmu_dir}, given by --fmu-dir or LBKAN_FMU_DIR)"
    if not source.is_file() or source.resolve().parent not in path.parents:
        return ""
    if key == "controller.fmu":
        return " (a relative path is looked for in the scenario's folder)"
    if "reference-fmus" in source.resolve().parts:
        return (" (looked for in the scenario's folder: the Modelica Reference FMUs are not in the repository; "
                "give the folder that holds fmi2/ and fmi3/ with --fmu-dir DIR or LBKAN_FMU_DIR)")
    return " (looked for in the scenario's folder; another folder: --fmu-dir DIR or LBKAN_FMU_DIR)"


def _project_fmus():
    from fmus import FMU_NAMES

    return FMU_NAMES


def _check_fmu_built(path: str) -> None:
    """A missing FMU that is one of the project's own: say the command that builds it."""
    p = Path(path)
    if not p.exists() and p.suffix == ".fmu" and p.stem in _project_fmus():
        raise ConfigError(f"FMU file {p} does not exist; it is one of the project's FMUs: build it with "
                          f"`lbkan-fmu fmu build --out {p.parent} {p.stem}`")


def _fmu_output_to(log_file) -> None:
    """In a run's child process (:mod:`cosim.run.isolate`): file descriptors 1 and 2 into ``log_file``.

    What an FMU's C code prints (``printf``, ``fprintf(stderr, ...)``) then
    lands in ``fmu.log`` and never in the tool's own output.  Once per run,
    not around every FMU call; the child reports to its parent through a pipe,
    so nothing of the tool's own goes to these descriptors — except its
    warnings (logging): they go on to the terminal, through a copy of the
    original descriptor 2 (:func:`_keep_tool_stderr`).  In the main process (a
    library user's, or a test's) nothing is redirected.
    """
    import multiprocessing
    import os
    import sys

    if multiprocessing.parent_process() is None:
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    _keep_tool_stderr()
    fd = os.open(log_file, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.dup2(fd, 1)
        os.dup2(fd, 2)
    finally:
        os.close(fd)


_TOOL_STDERR: list = []


def _keep_tool_stderr() -> None:
    """Once per child process: the tool's ``sys.stderr`` and logging's stream handlers onto a copy of
    descriptor 2 as it is now (the terminal), before descriptor 2 goes to ``fmu.log``."""
    import logging
    import os
    import sys

    if _TOOL_STDERR:
        return
    old = sys.stderr
    try:
        err = os.fdopen(os.dup(2), "w", buffering=1, encoding=getattr(old, "encoding", None) or "utf-8",
                        errors="backslashreplace")
    except OSError:
        return
    _TOOL_STDERR.append(err)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.StreamHandler) and handler.stream in (old, sys.__stderr__):
            handler.setStream(err)
            handler.addFilter(_once())      # a batch worker runs many runs: each line said once by it
    sys.stderr = err


def _once():
    seen: set[str] = set()

    def new(record) -> bool:
        text = record.getMessage()
        if text in seen:
            return False
        seen.add(text)
        return True
    return new


def initial_state(cfg: sc.PlantConfig, plant, rng: np.random.Generator) -> tuple[np.ndarray | None, str]:
    """``(x0, source)``: x(0) given, drawn from ``rng``, or None to keep the plant's own (``"fmu"``).

    The default (``x0`` empty) draws, except for a plant that keeps its own
    initial state by default (an FMU whose measured outputs are calculated) or
    has no states to draw (observe-only).
    """
    how = cfg.x0 if isinstance(cfg.x0, str) else ("given" if cfg.x0 else getattr(plant, "x0_default", "draw"))
    if how == "draw" and not plant.output_names:      # no states (observe-only): nothing to draw
        how = "fmu"
    if how == "given":
        return np.array(cfg.x0, dtype=float), "given"
    if how == "fmu":
        return None, "fmu"
    return rng.uniform(cfg.x0_low, cfg.x0_high, size=len(plant.output_names)), "drawn"
