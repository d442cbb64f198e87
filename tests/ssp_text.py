"""SSD texts and scenario files of SSP systems of the project's FMUs, for tests/test_ssp_*.py."""

from __future__ import annotations

import shutil
from pathlib import Path

from fmus.systems import actuator_system

HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="{version}" name="t">\n')
CTRL = {"inputs": [f"actuator.u{i}" for i in range(1, 5)], "states": [f"plant.x{i}" for i in range(1, 5)],
        "drift": [f"plant.f{i}" for i in range(1, 5)]}


def connectors(names_kinds, unit=None) -> str:
    u = f' unit="{unit}"' if unit else ""
    return "<ssd:Connectors>" + "".join(f'<ssd:Connector name="{n}" kind="{k}"><ssc:Real{u}/></ssd:Connector>'
                                        for n, k in names_kinds) + "</ssd:Connectors>"


def component(name, source, ins, outs, implementation="CoSimulation", extra="") -> str:
    return (f'<ssd:Component name="{name}" source="{source}" type="application/x-fmu-sharedlibrary" '
            f'implementation="{implementation}">' + connectors([(n, "input") for n in ins] +
                                                             [(n, "output") for n in outs]) + extra + "</ssd:Component>")


def connection(a, ac, b, bc, extra="") -> str:
    sa = f' startElement="{a}"' if a else ""
    eb = f' endElement="{b}"' if b else ""
    return f'<ssd:Connection{sa} startConnector="{ac}"{eb} endConnector="{bc}">{extra}</ssd:Connection>'


def nested_me(plant="four_state_fmi3.fmu") -> str:
    """A sub-system ``sub`` holding the actuator (CS) and the four-state plant as model exchange.

    The actuator's commands come in through the root's connectors ``cmd1..4`` and the sub-system's
    ``c1..4``; the plant's states go out through ``sub.y1..4`` to the root's ``y1..4``.
    """
    n = range(1, 5)
    sub = ('<ssd:System name="sub">' + connectors([(f"c{i}", "input") for i in n] + [(f"y{i}", "output") for i in n])
           + "<ssd:Elements>"
           + component("actuator", "resources/actuator_fmi2.fmu", [f"u{i}" for i in n], [f"tau{i}" for i in n])
           + component("plant", f"resources/{plant}", [f"u{i}" for i in n],
                       [f"x{i}" for i in n] + [f"f{i}" for i in n], "ModelExchange")
           + "</ssd:Elements><ssd:Connections>"
           + "".join(connection("", f"c{i}", "actuator", f"u{i}") for i in n)
           + "".join(connection("actuator", f"tau{i}", "plant", f"u{i}") for i in n)
           + "".join(connection("plant", f"x{i}", "", f"y{i}") for i in n)
           + "</ssd:Connections></ssd:System>")
    root = ('<ssd:System name="top">' + connectors([(f"cmd{i}", "input") for i in n] +
                                                   [(f"y{i}", "output") for i in n])
            + "<ssd:Elements>" + sub + "</ssd:Elements><ssd:Connections>"
            + "".join(connection("", f"cmd{i}", "sub", f"c{i}") for i in n)
            + "".join(connection("sub", f"y{i}", "", f"y{i}") for i in n)
            + "</ssd:Connections></ssd:System>")
    return HEAD.format(version="1.0") + root + "</ssd:SystemStructureDescription>\n"


def system_folder(tmp_path: Path, fmu_dir, ssd_text: str | None = None, names=("actuator_fmi2", "four_state_fmi2",
                                                                               "four_state_fmi3"),
                  resources: bool = False) -> Path:
    """A folder with the FMUs (in ``resources/`` when asked) and ``SystemStructure.ssd``; returns the SSD."""
    folder = tmp_path / "system"
    where = folder / "resources" if resources else folder
    where.mkdir(parents=True, exist_ok=True)
    for n in names:
        shutil.copyfile(fmu_dir[n], where / f"{n}.fmu")
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(actuator_system() if ssd_text is None else ssd_text, encoding="utf-8")
    return ssd


def ssp_scenario(path: Path, system: Path, duration: float, extra: str = "", key: str = "ssd",
                 ctrl: dict = CTRL, x0=(1.0, -2.0, 0.5, 3.0)) -> Path:
    """A scenario file of the system ``system`` (``key`` ssd or ssp), the controller on ``ctrl``'s names."""
    q = lambda names: "[" + ", ".join(f'"{n}"' for n in names) + "]"
    path.write_text(f'[run]\nduration = {duration}\nrecord_every = 1\n\n[plant]\nkind = "ssp"\n{key} = "{system}"\n'
                    f'inputs = {q(ctrl["inputs"])}\nstates = {q(ctrl["states"])}\n'
                    + (f'drift = {q(ctrl["drift"])}\n' if ctrl.get("drift") else "")
                    + f"x0 = [{', '.join(map(str, x0))}]\n{extra}")
    return path
