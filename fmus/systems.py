"""SSP system structures of the project's own FMUs, written next to them by ``lbkan-fmu fmu build``.

``actuator_four_state.ssd``: the paper plant split in two co-simulation FMUs,
the gain ``actuator_fmi2`` (``tau = K u``) ahead of ``four_state_fmi2``
(``actuator.tau_i -> plant.u_i``), an SSD in the FMUs' own folder (the
``.ssd``-in-a-folder form of SSP 1.0).  The controller drives
``actuator.u1..u4`` and measures ``plant.x1..x4``; under Gauss–Seidel the
system equals ``four_state_fmi2`` alone with ``input_scale = K``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .write_description import serialize

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"

#: The system files ``fmu build`` writes: {file name: (FMUs it needs, writer)}.
ACTUATOR_SSD = "actuator_four_state.ssd"


def _connector(parent: ET.Element, name: str, kind: str) -> None:
    c = ET.SubElement(parent, f"{{{SSD}}}Connector", name=name, kind=kind)
    ET.SubElement(c, f"{{{SSC}}}Real")


def actuator_system(n: int = 4, actuator: str = "actuator_fmi2.fmu", plant: str = "four_state_fmi2.fmu",
                    gain: float | None = None) -> str:
    """The SSD text: components ``actuator`` and ``plant`` (sources relative to the SSD), n connections.

    ``gain`` binds the actuator's ``K`` inline (``ssd:ParameterBindings``); None keeps the FMU's start value.
    """
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    ET.register_namespace("ssv", SSV)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name="actuator_four_state")
    system = ET.SubElement(root, f"{{{SSD}}}System", name="split_plant")
    elements = ET.SubElement(system, f"{{{SSD}}}Elements")
    for name, source, ins, outs in (("actuator", actuator, "u", "tau"), ("plant", plant, "u", "x")):
        comp = ET.SubElement(elements, f"{{{SSD}}}Component", name=name, source=source,
                             type="application/x-fmu-sharedlibrary", implementation="CoSimulation")
        box = ET.SubElement(comp, f"{{{SSD}}}Connectors")
        for i in range(1, n + 1):
            _connector(box, f"{ins}{i}", "input")
        for i in range(1, n + 1):
            _connector(box, f"{outs}{i}", "output")
        if name == "actuator" and gain is not None:
            bindings = ET.SubElement(comp, f"{{{SSD}}}ParameterBindings")
            values = ET.SubElement(ET.SubElement(bindings, f"{{{SSD}}}ParameterBinding"),
                                   f"{{{SSD}}}ParameterValues")
            ps = ET.SubElement(values, f"{{{SSV}}}ParameterSet", version="1.0", name="actuator")
            p = ET.SubElement(ET.SubElement(ps, f"{{{SSV}}}Parameters"), f"{{{SSV}}}Parameter", name="K")
            ET.SubElement(p, f"{{{SSV}}}Real", value=repr(float(gain)))
    conns = ET.SubElement(system, f"{{{SSD}}}Connections")
    for i in range(1, n + 1):
        ET.SubElement(conns, f"{{{SSD}}}Connection", startElement="actuator", startConnector=f"tau{i}",
                      endElement="plant", endConnector=f"u{i}")
    return serialize(root)


def write_systems(out_dir: Path, built: dict[str, Path]) -> dict[str, Path]:
    """Write the system files whose FMUs are in ``built`` into ``out_dir``; returns ``{file name: path}``."""
    out = {}
    if {"actuator_fmi2", "four_state_fmi2"} <= set(built):
        path = Path(out_dir) / ACTUATOR_SSD
        path.write_text(actuator_system(), encoding="utf-8")
        out[ACTUATOR_SSD] = path
    return out
