"""``lbkan-fmu fmu export --ssp PLANT.fmu``: the closed loop as an SSP that other masters run as it is.

The written ``.ssp`` (:func:`fmus.export.ssp.write_ssp`) holds three FMI 2.0
co-simulation FMUs: the controller a seeded run would use
(:func:`cosim.run.export_controller.export_controller`), the scenario's
reference as a generated component (:mod:`fmus.export.reference_fmu`: the
run's own drawn sinusoid or test signal) and the plant, wired as the
scenario's ``[plant]`` names it (``states`` → ``x[i]``, ``u[i]`` →
``inputs``), with the seed's ``x(0)`` and the ``start_values`` bound to the
plant in ``resources/x0.ssv``.  libcosim (``CosimExecution.from_ssp_file``)
and ``fmpy.ssp.simulation.simulate_ssp`` run it without driver code.

Everything is checked before the compiler runs: the output (a ``.ssp`` in
a writable folder), the plant file (an FMI 2.0 co-simulation ``.fmu``; a
plant ``.ssp`` of several FMUs is refused for now), the scenario (an FMU
plant naming its ``inputs`` and ``states``; no measurement noise or
injected disturbance, which the SSP cannot carry) and the controller kind.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from cosim.config import scenario as sc
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError


def check_plant_file(path: Path) -> Path:
    """``path`` as the plant of an exported loop: an existing FMI 2.0 co-simulation ``.fmu`` (one line if not)."""
    path = Path(path)
    if path.suffix == ".ssp":
        raise ConfigError(f"--ssp {path}: a plant .ssp (a system of several FMUs) is not supported by fmu export "
                          f"yet; give the plant as one .fmu")
    if path.suffix != ".fmu":
        raise ConfigError(f"--ssp {path}: expected the plant as a .fmu file (or .ssp), got {path.suffix or 'no suffix'}")
    if not path.is_file():
        raise ConfigError(f"--ssp {path}: no such file")
    from fmpy import read_model_description

    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:        # not a zip, no modelDescription.xml, malformed XML: fmpy's reasons vary
        raise ConfigError(f"--ssp {path}: not a readable FMU ({' '.join(str(exc).split())})") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise ConfigError(f"--ssp {path}: the SSP masters (libcosim, fmpy.ssp) run FMI 2.0 co-simulation FMUs; this "
                          f"is FMI {md.fmiVersion}{'' if md.coSimulation else ' without co-simulation'}")
    return path


def check_scenario(scenario: sc.Scenario, kind: str) -> None:
    """What the loop's SSP can carry of ``scenario`` (one line naming the key if not)."""
    p = scenario.plant
    if p.kind != "fmu":
        raise ConfigError(f"[plant] kind = {p.kind!r}: fmu export --ssp wires the controller to the plant FMU as "
                          f"[plant] names it: expected kind = \"fmu\" with inputs and states")
    p.check_actuated()
    if scenario.run.t0 != 0.0:
        raise ConfigError(f"[run] t0 = {scenario.run.t0}: the exported loop's SSP starts at 0 (its "
                          f"DefaultExperiment); set t0 = 0")
    if any(scenario.run.noise_sigma(p.n)):
        raise ConfigError("[run] measurement_noise: the exported loop's SSP has no measurement noise; set it to 0")
    if kind not in registry.exportable():
        raise ConfigError(f"cannot export controller {kind!r}: the C generator covers the Lyapunov-based "
                          f"controllers {', '.join(registry.exportable())}")


def _warn_outputs(plant_fmu: Path, targets) -> None:
    """A warning when x(0) goes to start values of outputs: libcosim applies no SSV value to an output."""
    import logging

    from fmpy import read_model_description

    causality = {v.name: v.causality for v in read_model_description(str(plant_fmu), validate=False).modelVariables}
    outputs = [t for t in targets if causality.get(t) == "output"]
    if outputs:
        logging.getLogger(__name__).warning(
            f"x(0) goes to the start values of the plant's outputs {', '.join(outputs)}: libcosim applies no "
            f"parameter value to an output (the plant starts there from its own initial state), fmpy.ssp does "
            f"(its parameter_set); for both, name parameters in [plant] x0_parameters or set x0 = \"fmu\"")


def export_loop_ssp(scenario: sc.Scenario, plant_fmu: Path, out: Path, kind: str | None = None,
                    seed: int | None = None, init: str | None = None, cc: str | None = None):
    """Write the loop's ``.ssp`` ``out``; returns ``(path, spec)`` (``spec``: the controller's ExportSpec).

    Parameters
    ----------
    scenario : Scenario
        Its ``[plant]`` (kind ``"fmu"``) names the wiring; its ``fmu`` is replaced by ``plant_fmu``.
    plant_fmu : Path
        The plant, an FMI 2.0 co-simulation FMU.
    out : Path
        The ``.ssp`` file to write.
    kind, seed, init, cc
        As :func:`cosim.run.export_controller.export_controller`.
    """
    from cosim.run.build import setup
    from cosim.run.export_controller import export_controller
    from fmus.export import reference_fmu
    from fmus.export.package_fmu import check_output, export_fmu
    from fmus.export.ssp import write_ssp

    out = check_output(Path(out), ".ssp")
    plant_fmu = check_plant_file(plant_fmu).resolve()
    kind = kind or scenario.controller.kind
    check_scenario(scenario, kind)
    scenario = scenario.replace(plant__fmu=str(plant_fmu))
    seed = scenario.run.seed if seed is None else seed
    s = setup(scenario, seed, kind)     # the names checked against the FMU; the seed's x(0) and reference
    try:
        if s.inject is not None:
            raise ConfigError("[disturbance]: the exported loop's SSP has no injected disturbance; remove the table")
        reference = reference_fmu.ReferenceSpec(s.reference.kernel_params(), scenario.plant.n)
        x0 = None if s.x0 is None else [float(v) for v in s.x0]
    finally:
        s.plant.close()
    p = scenario.plant
    if x0 is not None:
        _warn_outputs(plant_fmu, p.x0_parameters or p.states)
    with tempfile.TemporaryDirectory(prefix="export-ssp-") as tmp:
        ctrl, spec = export_controller(scenario, Path(tmp) / "controller.fmu", kind, seed, init, "2.0", cc)
        ref = export_fmu(reference, Path(tmp) / "reference.fmu", cc, kit=reference_fmu)
        partial = out.with_name(f".{out.name}.part")
        try:
            write_ssp(partial, ctrl, plant_fmu, p.inputs, p.states, x0, scenario.run.duration, scenario.run.step,
                      reference_fmu=ref, x0_names=p.x0_parameters or None, start_values=p.start_values)
            partial.replace(out)
        finally:
            partial.unlink(missing_ok=True)
    return out, spec
