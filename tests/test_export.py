"""The exported controller FMU on its own: validation, fmpy's slaves, FMU state, rebuild, limits, bad input.

The FMUs are driven through fmpy's ``FMU2Slave`` / ``FMU3Slave`` directly (not
through :mod:`cosim.run.controller_fmu`), and checked against the Python
controller or plain NumPy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from cosim.config import scenario as sc
from cosim.run.export_controller import export_controller
from cosim.run.controller_fmu import FMUController
from cosim.run.build import build_controller, streams
from lbkan_fmu.protocol import check_controller
from plants.four_state import FourStatePlant

H = 1e-3


class Slave:
    """An fmpy slave with access by variable name (FMI 2.0 ``x[i]`` scalars or FMI 3.0 arrays)."""

    def __init__(self, path, unzipdir=None, logger=None):
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.vars = {v.name: v for v in self.md.modelVariables}
        cls = FMU3Slave if self.v3 else FMU2Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzipdir or extract(str(path)),
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="ctrl")
        if self.v3:     # logger: FMI 3.0 only (an fmi3LogMessageCallback)
            self.fmu.instantiate(logMessage=logger) if logger else self.fmu.instantiate()
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vrs(self, name):
        if self.v3 or name in self.vars:
            return [self.vars[name].valueReference]
        i, out = 1, []
        while f"{name}[{i}]" in self.vars:
            out.append(self.vars[f"{name}[{i}]"].valueReference)
            i += 1
        return out

    def get(self, name):
        vrs = self.vrs(name)
        if self.v3:
            n = int(np.prod([int(d.start) for d in self.vars[name].dimensions])) if self.vars[name].dimensions else 1
            return np.array(self.fmu.getFloat64(vrs, nValues=n))
        return np.array(self.fmu.getReal(vrs))

    def set(self, name, values):
        vals = [float(v) for v in np.atleast_1d(values)]
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)(self.vrs(name), vals)

    def step(self, t, x, xd, xd_dot):
        self.set("x", x), self.set("xd", xd), self.set("xd_dot", xd_dot)
        u = self.get("u")
        self.fmu.doStep(t, H)
        return u

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``{"2.0": path, "3.0": path}``: the paper scenario's Lb-KAN of seed 0."""
    d = tmp_path_factory.mktemp("export")
    return {v: export_controller(sc.Scenario(), d / f"c{v[0]}.fmu", "lbkan", 0, fmi_version=v)[0]
            for v in ("2.0", "3.0")}


def _inputs(k):
    t = k * H
    x = np.array([np.sin(3 * t), np.cos(2 * t), 0.5 * np.sin(t), -np.cos(t)])
    return t, x, np.sin(t + np.arange(4)), np.cos(t + np.arange(4))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_validate_fmu_reports_nothing(exported, version):
    assert validate_fmu(str(exported[version])) == []


def test_a_plain_loop_over_fmu3slave_equals_our_run(exported):
    """The README's few lines: FMU3Slave + the built-in plant, against the Python controller."""
    scen = sc.Scenario().replace(run__duration=3.0)
    _, ref_rng, ctrl_rng = streams(0)
    py = build_controller(scen, ctrl_rng, "lbkan")
    py.reset()
    fmu = Slave(exported["3.0"])
    plants = [FourStatePlant(), FourStatePlant()]
    x0 = np.array([1.0, -2.0, 0.5, 3.0])
    ys = [p.reset(x0) for p in plants]
    du = 0.0
    for k in range(3000):
        t, _, xd, xd_dot = _inputs(k)
        u_f = fmu.step(t, ys[0], xd, xd_dot)
        u_p = py.step(t, ys[1], xd, xd_dot).copy()
        du = max(du, np.abs(u_f - u_p).max())
        ys = [plants[0].step(t, H, u_f).copy(), plants[1].step(t, H, u_p).copy()]
    fmu.close()
    assert du <= 1e-10
    assert np.abs(ys[0] - ys[1]).max() <= 1e-10


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_state_round_trip_is_bitwise(exported, version):
    s = Slave(exported[version])
    for k in range(300):
        s.step(*_inputs(k))
    state = s.fmu.getFMUState() if s.v3 else s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUState(state) if s.v3 else s.fmu.serializeFMUstate(state)
    first = [s.step(*_inputs(k)) for k in range(300, 600)]
    theta_first = s.get("theta")
    (s.fmu.setFMUState if s.v3 else s.fmu.setFMUstate)(state)
    again = [s.step(*_inputs(k)) for k in range(300, 600)]
    restored = s.fmu.deserializeFMUState(blob) if s.v3 else s.fmu.deSerializeFMUstate(blob)
    (s.fmu.setFMUState if s.v3 else s.fmu.setFMUstate)(restored)
    third = [s.step(*_inputs(k)) for k in range(300, 600)]
    assert np.array_equal(first, again) and np.array_equal(first, third)
    assert np.array_equal(theta_first, s.get("theta"))
    s.close()


def test_rebuilt_from_its_own_sources_gives_the_same_u(exported, tmp_path):
    fmu = exported["2.0"]
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path)
    lib = next((tmp_path / "binaries").rglob("*.so"))
    original = _run(Slave(fmu))
    lib.unlink()
    res = subprocess.run(["sh", str(tmp_path / "sources" / "build.sh"), str(lib)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert lib.is_file()
    rebuilt = _run(Slave(fmu, unzipdir=str(tmp_path)))
    assert np.array_equal(original, rebuilt)


def _run(slave, steps=500):
    us = [slave.step(*_inputs(k)) for k in range(steps)]
    slave.close()
    return us


def test_limits_and_input_maps_against_numpy(exported):
    """v = −Φ̂(Sx+o) − k_e e − k_s sgn(e) + ẋd with e = Sx + o − xd (state map S, o), u = clip(s v + c, u_min, u_max)
    (input map s, c); Φ̂ by the Python KAN."""
    from cosim.run.build import build_network

    net, _ = build_network(sc.Scenario(), "lbkan")
    s = Slave(exported["2.0"])
    theta0 = s.get("theta")
    scale, offset = np.array([2.0, -1.0, 0.5, 1.0]), np.array([0.1, 0.0, -0.3, 0.2])
    u_min, u_max = np.array([-1.0, -5.0, -0.2, -np.inf]), np.array([1.0, 0.3, 0.2, np.inf])
    in_scale, in_offset = np.array([1.5, -2.0, 1.0, 0.5]), np.array([0.0, 0.25, 0.0, -0.5])
    for name, v in (("state_scale", scale), ("state_offset", offset), ("u_min", u_min), ("u_max", u_max),
                    ("input_scale", in_scale), ("input_offset", in_offset)):
        s.set(name, v)
    x, xd, xd_dot = np.array([0.3, -0.7, 1.1, 2.0]), np.array([2.0, 0.2, -0.4, 0.5]), np.array([1.0, 0, 0, -1])
    s.set("x", x), s.set("xd", xd), s.set("xd_dot", xd_dot)
    v_fmu, clipped = s.get("v"), s.get("clipped")
    u = s.step(0.0, x, xd, xd_dot)
    xm = scale * x + offset
    phi = net.forward(xm, theta0)
    e = xm - xd
    v = -phi - 11.0 * e - 0.01 * np.sign(e) + xd_dot
    ref = np.clip(in_scale * v + in_offset, u_min, u_max)
    assert np.allclose(u, ref, rtol=0, atol=1e-13)
    assert np.allclose(v_fmu, v, rtol=0, atol=1e-13)
    assert np.array_equal(clipped, (ref != in_scale * v + in_offset).astype(float))
    assert np.abs(u).max() > 0 and (u == u_min).any() and (u == u_max).any()
    assert not np.array_equal(s.get("theta"), theta0)      # the update ran
    s.fmu.setBoolean([s.vars["adapt"].valueReference], [False])
    frozen = s.get("theta")
    for k in range(50):
        s.step(*_inputs(k))
    assert np.array_equal(s.get("theta"), frozen)
    s.close()


def test_a_warm_start_from_theta0_and_reset(exported):
    s = Slave(exported["2.0"])
    start = s.get("theta")
    s.fmu.reset()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set("theta0", 2 * start)
    s.fmu.exitInitializationMode()
    assert np.array_equal(s.get("theta"), 2 * start)
    assert s.get("theta_norm")[0] == pytest.approx(2 * np.linalg.norm(start), rel=1e-14)
    s.fmu.reset()
    assert np.array_equal(s.get("theta"), start)


def test_another_step_size_is_an_error_with_a_logged_reason(exported):
    messages = []
    s = Slave(exported["3.0"], logger=lambda env, status, cat, msg: messages.append(msg.decode()))
    with pytest.raises(Exception):
        s.fmu.doStep(0.0, 2e-3)
    assert any("design step" in m for m in messages)


def test_the_fmu_controller_meets_the_contract(exported):
    check_controller(lambda: FMUController(exported["2.0"], H))


def test_the_fmu_controller_refuses_another_step(exported):
    from lbkan_fmu.errors import ConfigError

    with pytest.raises(ConfigError, match="exported for the step 0.001 s"):
        FMUController(exported["3.0"], 2 * H)


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


def _one_line_exit_2(res):
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    return res.stderr


def test_export_bad_input(tmp_path):
    out = str(tmp_path / "c.fmu")
    assert "lqr" in _one_line_exit_2(_cli("fmu", "export", "--controller", "lqr", "--out", out))
    lqr = tmp_path / "lqr.toml"
    lqr.write_text('[controller]\nkind = "lqr"\n')
    assert "cannot export controller 'lqr'" in _one_line_exit_2(_cli("fmu", "export", str(lqr), "--out", out))
    assert "not found" in _one_line_exit_2(_cli("fmu", "export", "--out", out, "--cc", "no-such-cc"))
    assert "compiler" in _one_line_exit_2(_cli("fmu", "export", "--out", out, env={"CC": "no-such-cc"}))
    assert "initialisation is for" in _one_line_exit_2(
        _cli("fmu", "export", "--out", out, "--init", str(_other_architecture_init(tmp_path))))
    assert "alternatives" in _one_line_exit_2(_cli("fmu", "export", "--out", out, "--seed", "1", "--init", "x.npz"))
    assert not (tmp_path / "c.fmu").exists()
    missing = tmp_path / "run.toml"
    missing.write_text('[controller]\nkind = "fmu"\nfmu = "nowhere.fmu"\n')
    assert "controller.fmu" in _one_line_exit_2(_cli("run", str(missing), "--out", str(tmp_path / "o")))


def _other_architecture_init(tmp_path):
    from cosim.storage.init_files import SearchResult, save_init

    arch = {"widths": [4, 5, 4], "grid_size": 5, "spline_order": 3, "grid_ranges": [[-8.0, 8.0], [-2.0, 2.0]]}
    path = tmp_path / "kan-4-5-4.npz"
    save_init(path, SearchResult(np.zeros(360), 1.0, 0, np.ones(1), "lbkan", arch, "h", 0, 1, 1.0, 0.0))
    return path


def test_export_writes_the_fmu_and_says_what_it_is(tmp_path):
    res = _cli("fmu", "export", "--controller", "lblstm", "--seed", "4", "--fmi", "3", "--out",
               str(tmp_path / "L.fmu"))
    assert res.returncode == 0, res.stderr
    assert "lblstm (224 parameters" in res.stdout and "seed 4" in res.stdout
    names = zipfile.ZipFile(tmp_path / "L.fmu").namelist()
    assert {"modelDescription.xml", "sources/build.sh", "sources/buildDescription.xml",
            "sources/controller/lstm.c", "sources/include/fmi3Functions.h"} <= set(names)
    assert shutil.which("sh")
