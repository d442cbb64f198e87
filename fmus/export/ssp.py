"""An SSP (System Structure and Parameterization 1.0) that closes the loop of a controller FMU and a plant FMU.

:func:`write_ssp` packs both FMUs into ``resources/``, wires the plant's
states to the controller's ``x[i]`` and its ``u[i]`` back to the plant's
inputs, and exposes ``xd[i]`` and ``xd_dot[i]`` as inputs of the system (a
tool feeds them from its reference signal); ``resources/x0.ssv`` holds the
plant's initial state, bound to the plant component.  Any SSP tool can then
run the loop, e.g. ``fmpy.ssp.simulate_ssp`` (README, "The exported
controller").
"""

from __future__ import annotations

import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
X0_RESOURCE = "resources/x0.ssv"


def _connectors(parent, specs) -> None:
    box = ET.SubElement(parent, f"{{{SSD}}}Connectors")
    for name, kind in specs:
        ET.SubElement(ET.SubElement(box, f"{{{SSD}}}Connector", name=name, kind=kind), f"{{{SSC}}}Real")


def system_description(n: int, plant_inputs, plant_states, stop_time: float, step: float) -> str:
    """``SystemStructure.ssd``: components ``controller`` and ``plant``, the system inputs ``xd[i]``, ``xd_dot[i]``."""
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name="lbkan_loop")
    system = ET.SubElement(root, f"{{{SSD}}}System", name="loop")
    refs = [f"{g}[{i + 1}]" for g in ("xd", "xd_dot") for i in range(n)]
    _connectors(system, [(r, "input") for r in refs])
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    ctrl = ET.SubElement(elements, f"{{{SSD}}}Component", name="controller", source="resources/controller.fmu",
                         type="application/x-fmu-sharedlibrary")
    _connectors(ctrl, [(f"x[{i + 1}]", "input") for i in range(n)] + [(r, "input") for r in refs]
                + [(f"u[{i + 1}]", "output") for i in range(n)])
    plant = ET.SubElement(elements, f"{{{SSD}}}Component", name="plant", source="resources/plant.fmu",
                          type="application/x-fmu-sharedlibrary")
    _connectors(plant, [(s, "output") for s in plant_states] + [(u, "input") for u in plant_inputs])
    bindings = ET.SubElement(plant, f"{{{SSD}}}ParameterBindings")
    ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding", source=X0_RESOURCE)
    wires = ET.SubElement(system, f"{{{SSD}}}Connections")
    for i in range(n):
        ET.SubElement(wires, f"{{{SSD}}}Connection", startElement="plant", startConnector=plant_states[i],
                      endElement="controller", endConnector=f"x[{i + 1}]")
        ET.SubElement(wires, f"{{{SSD}}}Connection", startElement="controller", startConnector=f"u[{i + 1}]",
                      endElement="plant", endConnector=plant_inputs[i])
    for r in refs:
        ET.SubElement(wires, f"{{{SSD}}}Connection", startConnector=r, endElement="controller", endConnector=r)
    ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", startTime="0.0", stopTime=repr(float(stop_time)))
    ET.indent(root)
    del step        # SSP 1.0 has no step size; the tool's master chooses it (it must be the design step)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def parameter_values(values: dict[str, float]) -> str:
    """An ``.ssv`` parameter set (names as the bound component sees them)."""
    ET.register_namespace("ssv", SSV)
    root = ET.Element(f"{{{SSV}}}ParameterSet", version="1.0", name="x0")
    params = ET.SubElement(root, f"{{{SSV}}}Parameters")
    for name, value in values.items():
        ET.SubElement(ET.SubElement(params, f"{{{SSV}}}Parameter", name=name), f"{{{SSV}}}Real", value=repr(float(value)))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_ssp(out: Path, controller_fmu: Path, plant_fmu: Path, plant_inputs, plant_states, x0,
              stop_time: float = 100.0, step: float = 1e-3, component_prefix: str = "plant.") -> Path:
    """Write the ``.ssp`` ``out`` (returned).

    ``x0`` goes to the plant's ``plant_states`` start values; its names in
    ``x0.ssv`` carry ``component_prefix`` (fmpy's ``simulate_ssp`` applies a
    parameter set by full path, ``plant.x1``).
    """
    n = len(plant_states)
    if len(plant_inputs) != n or len(x0) != n:
        raise ValueError(f"plant_inputs, plant_states and x0 must have one length, got {len(plant_inputs)}, {n}, "
                         f"{len(x0)}")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", system_description(n, list(plant_inputs), list(plant_states), stop_time,
                                                              step))
        zf.write(controller_fmu, "resources/controller.fmu")
        zf.write(plant_fmu, "resources/plant.fmu")
        zf.writestr(X0_RESOURCE, parameter_values({component_prefix + s: v for s, v in zip(plant_states, x0)}))
    return Path(out)
