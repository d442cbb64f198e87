"""An SSP (System Structure and Parameterization 1.0) that closes the loop of a controller FMU and a plant FMU.

:func:`write_ssp` packs the FMUs into ``resources/``, wires the plant's
states to the controller's ``x[i]`` and its ``u[i]`` back to the plant's
inputs, and feeds ``xd[i]`` and ``xd_dot[i]`` either from a reference
component (``reference_fmu``: the generated FMU of
:mod:`fmus.export.reference_fmu`, so a master runs the loop with no code of
its own) or, without one, from inputs of the system (a tool feeds them from
its reference signal).  The plant's parameter values (the initial state,
and any start values) are written twice: ``resources/plant.ssv``
(:data:`PARAMETERS_RESOURCE`), bound to the plant component, names as the
plant sees them (``x1``; what libcosim and SSP 1.0 apply), and
``resources/x0.ssv`` (:data:`X0_RESOURCE`), not bound, names by their full
path (``plant.x1``): fmpy's ``simulate_ssp`` applies no binding of the SSD
itself, only the ``parameter_set`` it is handed, by full path
(``parameter_set=read_ssv(path, X0_RESOURCE)``).  Any SSP tool can then run
the loop: libcosim
(``CosimExecution.from_ssp_file``) and ``fmpy.ssp.simulation.simulate_ssp``
(docs/guide/export.md, "The loop as an SSP").
"""

from __future__ import annotations

import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
X0_RESOURCE = "resources/x0.ssv"
PARAMETERS_RESOURCE = "resources/plant.ssv"
FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass(frozen=True)
class PlantSystem:
    """A plant of several FMUs, written as the sub-system ``plant`` of the loop.

    ``components``: ``(name, fmu file, connectors)`` with connectors
    ``(name, kind)``; ``connections``: ``(start component, start connector,
    end component, end connector)`` inside the plant; ``parameters``:
    ``{component: {variable: value}}``.  The controller's ``plant_inputs`` /
    ``plant_states`` then name ``component.variable``; the sub-system's
    connectors are ``u[i]`` and ``x[i]`` (as the controller's: fmpy names a
    result by connector path, so ``plant.actuator.u1`` would be both the
    sub-system's connector and the component's), wired inside to them.
    """

    components: tuple
    connections: tuple = ()
    parameters: dict = field(default_factory=dict)


def _split(name: str) -> tuple[str, str]:
    comp, _, var = name.partition(".")
    return comp, var


def _connectors(parent, specs) -> None:
    box = ET.SubElement(parent, f"{{{SSD}}}Connectors")
    for name, kind in specs:
        ET.SubElement(ET.SubElement(box, f"{{{SSD}}}Connector", name=name, kind=kind), f"{{{SSC}}}Real")


def _wire(wires, start, start_connector, end, end_connector) -> None:
    """One connection; ``start`` / ``end`` ``None`` is the system itself (a system connector)."""
    attrs = {"startConnector": start_connector, "endConnector": end_connector}
    if start is not None:
        attrs["startElement"] = start
    if end is not None:
        attrs["endElement"] = end
    ET.SubElement(wires, f"{{{SSD}}}Connection", attrs)


def _plant_system(elements, system: PlantSystem, plant_inputs, plant_states, bound) -> None:
    """The sub-system ``plant``: its connectors (the wired names), components and connections inside."""
    sub = ET.SubElement(elements, f"{{{SSD}}}System", name="plant")
    _connectors(sub, [(f"x[{i + 1}]", "output") for i in range(len(plant_states))]
                + [(f"u[{i + 1}]", "input") for i in range(len(plant_inputs))])
    inner = ET.SubElement(sub, f"{{{SSD}}}Elements")
    for name, _, connectors in system.components:
        comp = ET.SubElement(inner, f"{{{SSD}}}Component", name=name, source=f"resources/plant/{name}.fmu",
                             type=FMU_TYPE)
        _connectors(comp, connectors)
        if name in bound:
            bindings = ET.SubElement(comp, f"{{{SSD}}}ParameterBindings")
            ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding", source=f"resources/plant/{name}.ssv")
    wires = ET.SubElement(sub, f"{{{SSD}}}Connections")
    for a, ac, b, bc in system.connections:
        _wire(wires, a, ac, b, bc)
    for i, x in enumerate(plant_states):
        _wire(wires, *_split(x), None, f"x[{i + 1}]")
    for i, u in enumerate(plant_inputs):
        _wire(wires, None, f"u[{i + 1}]", *_split(u))


def system_description(n: int, plant_inputs, plant_states, stop_time: float, step: float,
                       reference: bool = False, parameters: bool = True, subsystem: PlantSystem | None = None,
                       bound=()) -> str:
    """``SystemStructure.ssd``: components ``controller`` and ``plant``, and ``reference`` (outputs
    ``xd[i]``, ``xd_dot[i]``) if ``reference``, else the system inputs ``xd[i]``, ``xd_dot[i]``;
    ``parameters``: bind :data:`PARAMETERS_RESOURCE` to the plant.  With ``subsystem``, ``plant`` is that
    sub-system, its components in ``bound`` bound to ``resources/plant/<name>.ssv``."""
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name="lbkan_loop")
    system = ET.SubElement(root, f"{{{SSD}}}System", name="loop")
    refs = [f"{g}[{i + 1}]" for g in ("xd", "xd_dot") for i in range(n)]
    if not reference:
        _connectors(system, [(r, "input") for r in refs])
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    ctrl = ET.SubElement(elements, f"{{{SSD}}}Component", name="controller", source="resources/controller.fmu",
                         type=FMU_TYPE)
    _connectors(ctrl, [(f"x[{i + 1}]", "input") for i in range(n)] + [(r, "input") for r in refs]
                + [(f"u[{i + 1}]", "output") for i in range(n)])
    if reference:
        ref = ET.SubElement(elements, f"{{{SSD}}}Component", name="reference", source="resources/reference.fmu",
                            type=FMU_TYPE)
        _connectors(ref, [(r, "output") for r in refs])
    if subsystem is not None:
        _plant_system(elements, subsystem, plant_inputs, plant_states, bound)
        plant_inputs, plant_states = [f"u[{i + 1}]" for i in range(n)], [f"x[{i + 1}]" for i in range(n)]
    else:
        plant = ET.SubElement(elements, f"{{{SSD}}}Component", name="plant", source="resources/plant.fmu",
                              type=FMU_TYPE)
        _connectors(plant, [(s, "output") for s in plant_states] + [(u, "input") for u in plant_inputs])
        if parameters:
            bindings = ET.SubElement(plant, f"{{{SSD}}}ParameterBindings")
            ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding", source=PARAMETERS_RESOURCE)
    wires = ET.SubElement(system, f"{{{SSD}}}Connections")
    for i in range(n):
        _wire(wires, "plant", plant_states[i], "controller", f"x[{i + 1}]")
        _wire(wires, "controller", f"u[{i + 1}]", "plant", plant_inputs[i])
    for r in refs:
        _wire(wires, "reference" if reference else None, r, "controller", r)
    ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime="0.0", stopTime=repr(float(stop_time)))
    ET.indent(root)
    del step        # SSP 1.0 has no step size; the tool's master chooses it (it must be the design step)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def parameter_values(values: dict[str, float]) -> str:
    """An ``.ssv`` parameter set (names as given: the bound component's variables, or full paths);
    a ``bool`` value is a Boolean parameter, any other number a Real."""
    ET.register_namespace("ssv", SSV)
    root = ET.Element(f"{{{SSV}}}ParameterSet", version="1.0", name="x0")
    params = ET.SubElement(root, f"{{{SSV}}}Parameters")
    for name, value in values.items():
        param = ET.SubElement(params, f"{{{SSV}}}Parameter", name=name)
        if isinstance(value, bool):
            ET.SubElement(param, f"{{{SSV}}}Boolean", value="true" if value else "false")
        else:
            ET.SubElement(param, f"{{{SSV}}}Real", value=repr(float(value)))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


@dataclass(frozen=True)
class LoopPlant:
    """The plant side of the loop :func:`write_ssp` closes.

    ``fmu`` the plant FMU (unused with ``system``); ``inputs``, ``states`` (n names each) the
    variables the controller drives and measures; ``x0`` (n values, or ``None``: the plant keeps its
    own initial state) goes to ``x0_names`` (default ``states``: their start values);
    ``start_values`` (by plant variable name) are further parameter values; ``system``: the plant is
    that :class:`PlantSystem` (every name is then ``component.variable``, and the values go to each
    component's own ``resources/plant/<component>.ssv``).
    """

    fmu: Path | None
    inputs: tuple
    states: tuple
    x0: tuple | None
    x0_names: tuple | None = None
    start_values: dict | None = None
    system: PlantSystem | None = None


def write_ssp(out: Path, controller_fmu: Path, plant: LoopPlant, stop_time: float = 100.0, step: float = 1e-3,
              component_prefix: str = "plant.", reference_fmu: Path | None = None) -> Path:
    """Write the ``.ssp`` ``out`` (returned): ``controller_fmu`` closing the loop of ``plant``.

    The names in :data:`X0_RESOURCE` carry ``component_prefix`` (those of
    :data:`PARAMETERS_RESOURCE` do not).  ``reference_fmu``: the reference component (module docstring).
    """
    plant_fmu, plant_inputs, plant_states, x0 = plant.fmu, plant.inputs, plant.states, plant.x0
    x0_names, start_values, system = plant.x0_names, plant.start_values, plant.system
    n = len(plant_states)
    x0_names = list(plant_states if x0_names is None else x0_names)
    if len(plant_inputs) != n or (x0 is not None and len(x0) != len(x0_names)):
        raise ValueError(f"plant_inputs, plant_states and x0 must have one length, got {len(plant_inputs)}, {n}, "
                         f"{None if x0 is None else len(x0)}")
    values = dict(start_values or {})
    if x0 is not None:
        values.update(zip(x0_names, (float(v) for v in x0)))
    per = {}                    # a system's values by component
    if system is not None:
        per = {c: dict(v) for c, v in system.parameters.items() if v}
        for name, value in values.items():
            comp, var = _split(name)
            per.setdefault(comp, {})[var] = value
        values = {f"{c}.{k}": v for c, vs in per.items() for k, v in vs.items()}
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", system_description(n, list(plant_inputs), list(plant_states), stop_time,
                                                              step, reference_fmu is not None, bool(values), system,
                                                              tuple(per)))
        zf.write(controller_fmu, "resources/controller.fmu")
        if reference_fmu is not None:
            zf.write(reference_fmu, "resources/reference.fmu")
        if system is None:
            zf.write(plant_fmu, "resources/plant.fmu")
        else:
            for name, fmu, _ in system.components:
                zf.write(fmu, f"resources/plant/{name}.fmu")
            for comp, vs in per.items():
                zf.writestr(f"resources/plant/{comp}.ssv", parameter_values(vs))
        if values and system is None:
            zf.writestr(PARAMETERS_RESOURCE, parameter_values(values))
            zf.writestr(X0_RESOURCE, parameter_values({component_prefix + k: v for k, v in values.items()}))
    return Path(out)
