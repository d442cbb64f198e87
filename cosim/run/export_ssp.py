"""``lbkan-fmu fmu export --ssp PLANT.fmu``: the closed loop as an SSP that other masters run as it is.

The written ``.ssp`` (:func:`fmus.export.ssp.write_ssp`) holds three FMI 2.0
co-simulation FMUs: the controller a seeded run would use
(:func:`cosim.run.export_controller.export_controller`), the scenario's
reference as a generated component (:mod:`fmus.export.reference_fmu`: the
run's own drawn sinusoid or test signal) and the plant, wired as the
scenario's ``[plant]`` names it (``states`` → ``x[i]``, ``u[i]`` →
``inputs``), with the seed's ``x(0)`` and the ``start_values`` bound to the
plant (:mod:`fmus.export.ssp`).  A plant ``.ssp`` / ``.ssd`` (``[plant] kind =
"ssp"``, read by :func:`plants.ssp.ssd.read_ssp`) goes in as the sub-system
``plant`` (:func:`plant_system`).  libcosim (``CosimExecution.from_ssp_file``;
a single plant FMU: it reads no sub-system) and
``fmpy.ssp.simulation.simulate_ssp`` run it without driver code.

Everything is checked before the compiler runs: the output (a ``.ssp`` in
a writable folder), the plant file (an FMI 2.0 co-simulation ``.fmu``, or a
system of them), the scenario (an FMU or SSP plant naming its ``inputs`` and
``states``; no measurement noise or injected disturbance, which the SSP
cannot carry; ``t0 = 0``) and the controller kind.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from cosim.config import scenario as sc
from lbkan_fmu import registry
from lbkan_fmu.errors import ConfigError


SYSTEM_SUFFIXES = (".ssp", ".ssd")


def check_plant_file(path: Path, what: str = "") -> Path:
    """``path`` as the plant of an exported loop: an existing FMI 2.0 co-simulation ``.fmu``, or an ``.ssp`` /
    ``.ssd`` system (its components checked by :func:`plant_system`); one line if not."""
    path = Path(path)
    what = what or f"--ssp {path}"
    if path.suffix in SYSTEM_SUFFIXES and not what.startswith("component"):
        if not path.is_file():
            raise ConfigError(f"{what}: no such file")
        return path
    if path.suffix != ".fmu":
        raise ConfigError(f"{what}: expected the plant as a .fmu file (or .ssp), got {path.suffix or 'no suffix'}")
    if not path.is_file():
        raise ConfigError(f"{what}: no such file")
    from fmpy import read_model_description

    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:        # not a zip, no modelDescription.xml, malformed XML: fmpy's reasons vary
        raise ConfigError(f"{what}: not a readable FMU ({' '.join(str(exc).split())})") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise ConfigError(f"{what}: the SSP masters (libcosim, fmpy.ssp) run FMI 2.0 co-simulation FMUs; this "
                          f"is FMI {md.fmiVersion}{'' if md.coSimulation else ' without co-simulation'}")
    return path


def check_scenario(scenario: sc.Scenario, kind: str) -> None:
    """What the loop's SSP can carry of ``scenario`` (one line naming the key if not)."""
    p = scenario.plant
    if p.kind not in ("fmu", "ssp"):
        raise ConfigError(f"[plant] kind = {p.kind!r}: fmu export --ssp wires the controller to the plant FMU as "
                          f"[plant] names it: expected kind = \"fmu\" (or \"ssp\") with inputs and states")
    p.check_actuated()
    if scenario.run.t0 != 0.0:
        raise ConfigError(f"[run] t0 = {scenario.run.t0}: the exported loop's SSP starts at 0 (its "
                          f"DefaultExperiment); set t0 = 0")
    if any(scenario.run.noise_sigma(p.n)):
        raise ConfigError("[run] measurement_noise: the exported loop's SSP has no measurement noise; set it to 0")
    if kind not in registry.exportable():
        raise ConfigError(f"cannot export controller {kind!r}: the C generator covers the Lyapunov-based "
                          f"controllers {', '.join(registry.exportable())}")


def plant_system(path: Path, p: sc.PlantConfig):
    """The :class:`fmus.export.ssp.PlantSystem` of the plant system ``path`` (read by :func:`plants.ssp.ssd.read_ssp`).

    Taken: one level of FMI 2.0 co-simulation components, connections
    between them without transformation (``[plant] override`` cuts), the
    controller wired to ``component.variable`` names.  Refused (one line):
    nested sub-systems, a connection from the system's own connectors or
    with a linear transformation / unit conversion, a name that is not
    ``component.variable`` of a component.
    """
    from fmus.export.ssp import PlantSystem
    from plants.ssp.ssd import read_ssp

    st = read_ssp(path)
    try:
        names = {c.name for c in st.components}
        for c in st.components:
            if "." in c.name:
                raise ConfigError(f"--ssp {path}: component {c.name} is in a sub-system; the loop's SSP takes the "
                                  f"plant's components at one level")
            check_plant_file(c.fmu, f"component {c.name} of {path}")
        for name in (*p.inputs, *p.states):
            comp, _, var = name.partition(".")
            if comp not in names or not var:
                raise ConfigError(f"[plant] {name!r}: the loop's SSP wires the controller to component.variable "
                                  f"of {path} (components {', '.join(sorted(names))})")
        wires = []
        for w in st.connections:
            if w.target[0] + "." + w.target[1] in p.override:
                continue
            if not w.source[0]:
                raise ConfigError(f"--ssp {path}: {w.target[0]}.{w.target[1]} is fed by the system connector "
                                  f"{w.source[1]}; the loop's SSP wires components only")
            if (w.factor, w.offset) != (1.0, 0.0):
                raise ConfigError(f"--ssp {path}: the connection {w.source[0]}.{w.source[1]} -> {w.target[0]}."
                                  f"{w.target[1]} has a linear transformation or unit conversion, which the loop's "
                                  f"SSP does not write")
            wires.append((*w.source, *w.target))
        wired = {}
        for name, kind in [(u, "input") for u in p.inputs] + [(x, "output") for x in p.states]:
            comp, _, var = name.partition(".")
            wired.setdefault(comp, []).append((var, kind))
        components = []
        for c in st.components:
            own = [(k.name, k.kind) for k in c.connectors if k.kind in ("input", "output")]
            extra = [w for w in wired.get(c.name, []) if w[0] not in {k for k, _ in own}]
            components.append((c.name, c.fmu, tuple(own + extra)))
        params = {c.name: {k: v for k, (v, _) in c.parameters.items()} for c in st.components}
        return PlantSystem(tuple(components), tuple(wires), params), [(c.name, c.fmu) for c in st.components]
    finally:
        st.close()


def _warn_outputs(fmus, targets) -> None:
    """A warning when x(0) goes to start values of outputs: libcosim applies no SSV value to an output.

    ``fmus``: ``[(component, fmu file)]`` (a single FMU: ``[("", file)]``, names unprefixed).
    """
    import logging

    from fmpy import read_model_description

    causality = {}
    for comp, fmu in fmus:
        for v in read_model_description(str(fmu), validate=False).modelVariables:
            causality[f"{comp}.{v.name}" if comp else v.name] = v.causality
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
        The plant, an FMI 2.0 co-simulation FMU, or an ``.ssp`` / ``.ssd`` system of them
        (:func:`plant_system`; the scenario's ``[plant] kind = "ssp"``).
    out : Path
        The ``.ssp`` file to write.
    kind, seed, init, cc
        As :func:`cosim.run.export_controller.export_controller`.
    """
    from cosim.run.build import setup
    from cosim.run.export_controller import export_controller
    from fmus.export import reference_fmu
    from fmus.export.package_fmu import check_output, export_fmu
    from fmus.export.ssp import LoopPlant, write_ssp

    out = check_output(Path(out), ".ssp")
    plant_fmu = check_plant_file(plant_fmu).resolve()
    kind = kind or scenario.controller.kind
    check_scenario(scenario, kind)
    system = plant_fmu.suffix in SYSTEM_SUFFIXES
    if system != (scenario.plant.kind == "ssp"):
        raise ConfigError(f"--ssp {plant_fmu}: [plant] kind = {scenario.plant.kind!r} names the variables of "
                          f"{'an SSP system' if scenario.plant.kind == 'ssp' else 'one FMU'}; give a "
                          f"{'.ssp or .ssd' if scenario.plant.kind == 'ssp' else '.fmu'} plant")
    if system:
        key = plant_fmu.suffix[1:]
        scenario = scenario.replace(**{"plant__ssp": "", "plant__ssd": "", f"plant__{key}": str(plant_fmu)})
    else:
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
    plant, fmus = plant_system(plant_fmu, p) if system else (None, [("", plant_fmu)])
    if x0 is not None:
        _warn_outputs(fmus, p.x0_parameters or p.states)
    with tempfile.TemporaryDirectory(prefix="export-ssp-") as tmp:
        ctrl, spec = export_controller(scenario, Path(tmp) / "controller.fmu", kind, seed, init, "2.0", cc)
        ref = export_fmu(reference, Path(tmp) / "reference.fmu", cc)
        partial = out.with_name(f".{out.name}.part")
        try:
            side = LoopPlant(plant_fmu, tuple(p.inputs), tuple(p.states), x0, tuple(p.x0_parameters) or None,
                             p.start_values, plant)
            write_ssp(partial, ctrl, side, scenario.run.duration, scenario.run.step, reference_fmu=ref)
            partial.replace(out)
        finally:
            partial.unlink(missing_ok=True)
    return out, spec
