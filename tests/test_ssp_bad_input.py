"""Bad SSP systems: one line naming the problem, exit 2 (through ``lbkan-fmu run``), and what the SSD's
parameters and transformations do when they are right."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from fmus.systems import actuator_system
from plants.fmu.plant import FMUPlant
from plants.ssp.system import SSPPlant
from tests.ssp_text import CTRL, HEAD, component, connection, ssp_scenario, system_folder

N = range(1, 5)


def cli(*args, tmp):
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env)


def one_line_exit_2(tmp_path, scenario, fragment):
    res = cli("run", str(scenario), "--out", str(tmp_path / "o"), tmp=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert fragment in res.stderr, res.stderr
    return res.stderr


def two_fmu_text(extra_elements="", extra_connections="", plant_ins=None, conn=None) -> str:
    """actuator -> plant (CS), with room for more elements and connections."""
    conn = conn or "".join(connection("actuator", f"tau{i}", "plant", f"u{i}") for i in N)
    return (HEAD.format(version="1.0") + '<ssd:System name="s"><ssd:Elements>'
            + component("actuator", "actuator_fmi2.fmu", [f"u{i}" for i in N], [f"tau{i}" for i in N])
            + component("plant", "four_state_fmi2.fmu", plant_ins or [f"u{i}" for i in N],
                        [f"x{i}" for i in N] + [f"f{i}" for i in N])
            + extra_elements + "</ssd:Elements><ssd:Connections>" + conn + extra_connections
            + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>")


def run_bad(tmp_path, fmu_dir, text, fragment, ctrl=CTRL, extra=""):
    ssd = system_folder(tmp_path, fmu_dir, text)
    return one_line_exit_2(tmp_path, ssp_scenario(tmp_path / "s.toml", ssd, 0.1, extra, ctrl=ctrl), fragment)


def test_an_algebraic_loop_is_refused_with_the_cycle_named(fmu_dir, tmp_path):
    loop = component("gain", "actuator_fmi2.fmu", ["u1"], ["tau1"])
    text = two_fmu_text(loop, connection("gain", "tau1", "gain", "u1"))
    err = run_bad(tmp_path, fmu_dir, text, "algebraic loop")
    assert "gain.tau1 -> gain.u1 -> gain.tau1" in err or "gain.u1 -> gain.tau1 -> gain.u1" in err


def test_a_loop_through_two_components_is_named_in_order(fmu_dir, tmp_path):
    gains = (component("g1", "actuator_fmi2.fmu", ["u1"], ["tau1"])
             + component("g2", "actuator_fmi2.fmu", ["u1"], ["tau1"]))
    text = two_fmu_text(gains, connection("g1", "tau1", "g2", "u1") + connection("g2", "tau1", "g1", "u1"))
    err = run_bad(tmp_path, fmu_dir, text, "algebraic loop")
    assert "g1.tau1 -> g2.u1 -> g2.tau1 -> g1.u1 -> g1.tau1" in err


def test_a_false_loop_runs_with_no_feedthrough(fmu_dir, tmp_path):
    loop = component("gain", "actuator_fmi2.fmu", ["u1"], ["tau1"])
    ssd = system_folder(tmp_path, fmu_dir, two_fmu_text(loop, connection("gain", "tau1", "gain", "u1")))
    from plants.ssp.system import SSPOptions

    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"], options=SSPOptions(no_feedthrough=["gain.tau1"])) as p:
        p.reset()
        p.step(0.0, 0.01, np.ones(4))


@pytest.mark.parametrize("unit_a, unit_b, type_b, fragment", [
    (None, None, "Integer", "joins a Real to a Integer"),
    ("m", "s", "Real", "joins unit 'm' to the incompatible unit 's'"),
])
def test_incompatible_types_and_units_are_refused(fmu_dir, tmp_path, unit_a, unit_b, type_b, fragment):
    ua = f' unit="{unit_a}"' if unit_a else ""
    ub = f' unit="{unit_b}"' if unit_b else ""
    units = ('<ssc:Units><ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>'
             '<ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit></ssc:Units>')
    text = two_fmu_text()
    text = text.replace('<ssd:Connector name="tau1" kind="output"><ssc:Real/>',
                        f'<ssd:Connector name="tau1" kind="output"><ssc:Real{ua}/>')
    plant_u1 = text.index('<ssd:Component name="plant"')
    head, tail = text[:plant_u1], text[plant_u1:]
    tail = tail.replace('<ssd:Connector name="u1" kind="input"><ssc:Real/>',
                        f'<ssd:Connector name="u1" kind="input"><ssc:{type_b}{ub}/>', 1)
    text = (head + tail).replace("</ssd:System>", "</ssd:System>" + units)
    run_bad(tmp_path, fmu_dir, text, fragment)


def test_a_unit_conversion_and_a_linear_transformation_apply(fmu_dir, tmp_path):
    """tau1 in kN to u1 in N (factor 1000) then a transformation 0.5 x + 0.25 (a connection's own):
    the plant gets (1000·tau1)... composed as y = (0.5·x + 0.25)·1000."""
    units = ('<ssc:Units><ssc:Unit name="N"><ssc:BaseUnit kg="1" m="1" s="-2"/></ssc:Unit>'
             '<ssc:Unit name="kN"><ssc:BaseUnit kg="1" m="1" s="-2" factor="1000"/></ssc:Unit></ssc:Units>')
    conn = (connection("actuator", "tau1", "plant", "u1",
                       '<ssc:LinearTransformation factor="0.5" offset="0.25"/>')
            + "".join(connection("actuator", f"tau{i}", "plant", f"u{i}") for i in range(2, 5)))
    text = two_fmu_text(conn=conn).replace("</ssd:System>", "</ssd:System>" + units)
    text = text.replace('<ssd:Connector name="tau1" kind="output"><ssc:Real/>',
                        '<ssd:Connector name="tau1" kind="output"><ssc:Real unit="kN"/>')
    i = text.index('<ssd:Component name="plant"')
    text = text[:i] + text[i:].replace('<ssd:Connector name="u1" kind="input"><ssc:Real/>',
                                       '<ssd:Connector name="u1" kind="input"><ssc:Real unit="N"/>', 1)
    ssd = system_folder(tmp_path, fmu_dir, text)
    names = [f"{v}{i}" for v in ("u", "x") for i in N]
    u = np.array([0.3, -0.7, 1.1, -0.2])
    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"]) as sys_, FMUPlant(fmu_dir["four_state_fmi2"], names[:4],
                                                                        names[4:]) as one:
        sys_.reset((1.0, 2.0, 3.0, 4.0))
        one.reset((1.0, 2.0, 3.0, 4.0))
        tau = 2.0 * u
        fed = tau.copy()
        fed[0] = tau[0] * 500.0 + 250.0
        assert np.array_equal(sys_.step(0.0, 0.01, u), one.step(0.0, 0.01, fed))


@pytest.mark.parametrize("edit, fragment", [
    (lambda t: t.replace('endConnector="u3"', 'endConnector="u9"'), "unknown connector 'u9'"),
    (lambda t: t.replace('startElement="actuator" startConnector="tau2"', 'startElement="motor" '
                         'startConnector="tau2"'), "unknown element 'motor'"),
    (lambda t: t.replace('source="four_state_fmi2.fmu"', 'source="resources/missing.fmu"'),
     "FMU 'resources/missing.fmu' not found"),
])
def test_unknown_connectors_components_and_missing_fmus(fmu_dir, tmp_path, edit, fragment):
    run_bad(tmp_path, fmu_dir, edit(two_fmu_text()), fragment)


def test_a_controller_name_of_an_unknown_component(fmu_dir, tmp_path):
    ctrl = {**CTRL, "inputs": ["motor.u1", *CTRL["inputs"][1:]]}
    run_bad(tmp_path, fmu_dir, two_fmu_text(), "'motor.u1' names no component", ctrl=ctrl)


def test_a_component_name_with_a_dot_is_refused(fmu_dir, tmp_path):
    text = two_fmu_text().replace('name="actuator"', 'name="act.uator"')
    run_bad(tmp_path, fmu_dir, text, "element name 'act.uator' must be non-empty and contain no dot")


SSV = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv='
       '"http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="p"><ssv:Parameters>'
       '<ssv:Parameter name="{name}"><ssv:Real value="{value}"/></ssv:Parameter></ssv:Parameters>'
       '</ssv:ParameterSet>\n')
BINDING = '<ssd:ParameterBindings><ssd:ParameterBinding source="params.ssv"/></ssd:ParameterBindings>'


def with_ssv(tmp_path, fmu_dir, name, value):
    text = two_fmu_text().replace("</ssd:Connectors></ssd:Component>", "</ssd:Connectors>" + BINDING
                                  + "</ssd:Component>", 1)
    ssd = system_folder(tmp_path, fmu_dir, text)
    (ssd.parent / "params.ssv").write_text(SSV.format(name=name, value=value))
    return ssd


def test_an_ssv_parameter_that_does_not_exist(fmu_dir, tmp_path):
    ssd = with_ssv(tmp_path, fmu_dir, "Kx", 3.0)
    one_line_exit_2(tmp_path, ssp_scenario(tmp_path / "s.toml", ssd, 0.1),
                    "SSV params.ssv: parameter 'Kx' is not a variable of component 'actuator'")


def test_an_ssv_parameter_sets_the_gain(fmu_dir, tmp_path):
    ssd = with_ssv(tmp_path, fmu_dir, "K", 3.0)
    names = [f"{v}{i}" for v in ("u", "x") for i in N]
    u = np.array([0.3, -0.7, 1.1, -0.2])
    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"]) as sys_, FMUPlant(fmu_dir["four_state_fmi2"], names[:4],
                                                                        names[4:]) as one:
        sys_.reset(), one.reset()
        assert np.array_equal(sys_.step(0.0, 0.01, u), one.step(0.0, 0.01, 3.0 * u))


def test_a_driven_input_fed_by_a_connection_needs_override(fmu_dir, tmp_path):
    ctrl = {**CTRL, "inputs": [f"plant.u{i}" for i in N]}
    run_bad(tmp_path, fmu_dir, two_fmu_text(), "plant.u1 is also fed by the connection from actuator.tau1; name "
                                               "it in [plant] override", ctrl=ctrl)
    ssd = system_folder(tmp_path / "ok", fmu_dir, two_fmu_text())
    from plants.ssp.system import SSPOptions

    names = [f"{v}{i}" for v in ("u", "x") for i in N]
    u = np.array([0.3, -0.7, 1.1, -0.2])
    with SSPPlant(ssd, ctrl["inputs"], CTRL["states"], options=SSPOptions(override=ctrl["inputs"])) as sys_, \
            FMUPlant(fmu_dir["four_state_fmi2"], names[:4], names[4:]) as one:
        sys_.reset(), one.reset()
        assert np.array_equal(sys_.step(0.0, 0.01, u), one.step(0.0, 0.01, u))     # the connection is cut


def test_a_zip_slip_member_of_an_ssp_is_refused(fmu_dir, tmp_path):
    ssp = tmp_path / "evil.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", actuator_system())
        zf.write(fmu_dir["actuator_fmi2"], "actuator_fmi2.fmu")
        zf.writestr("../outside.txt", "x")
    one_line_exit_2(tmp_path, ssp_scenario(tmp_path / "s.toml", ssp, 0.1, key="ssp"),
                    "has a '..' component")
    assert not (tmp_path.parent / "outside.txt").exists()


def test_an_ssp_zip_runs(fmu_dir, tmp_path):
    ssp = tmp_path / "good.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", actuator_system(actuator="resources/actuator_fmi2.fmu",
                                                           plant="resources/four_state_fmi2.fmu", gain=2.0))
        zf.write(fmu_dir["actuator_fmi2"], "resources/actuator_fmi2.fmu")
        zf.write(fmu_dir["four_state_fmi2"], "resources/four_state_fmi2.fmu")
    res = cli("run", str(ssp_scenario(tmp_path / "s.toml", ssp, 0.2, key="ssp")), "--out", str(tmp_path / "o"),
              tmp=tmp_path)
    assert res.returncode == 0, res.stderr
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("lbkan-ssp-")]
