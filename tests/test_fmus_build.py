"""Build the project's own FMUs (fmus/) and check them against independent references.

Every FMU is built once per session into a temporary folder; instances are
always freed and extraction folders removed.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from contextlib import contextmanager
from ctypes import c_double
from fnmatch import fnmatch
from itertools import count
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2LastSuccessfulTime, fmi2Terminated)
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

import fmus
from fmus import FMU_NAMES, build_fmu

X0 = (1.0, -2.0, 0.5, 3.0)
U = (0.3, -0.7, 1.1, -0.2)
_ids = count()


@pytest.fixture(scope="module")
def built(fmu_dir) -> dict[str, Path]:
    return fmu_dir      # built once per session (tests/conftest.py)


# ---------------------------------------------------------------- references

def paper_f(x):
    pi = math.pi
    return np.array([
        4.0 * math.tanh(x[0] + math.sin(pi * x[1])),
        5.0 * math.exp(-(x[1] * x[1] + x[2] * x[2])) - 2.0,
        3.0 * math.sin(pi * (x[0] + x[3])) + 2.0 * math.cos(pi * (x[2] + x[1])),
        4.0 / (1.0 + math.exp(-(x[0] - x[1]))) + math.sin(2.0 * x[3]) - 2.0,
    ])


def rigid_f(w, J=(0.12, 0.09, 0.17), c=0.05):
    h = [J[i] * w[i] for i in range(3)]
    cross = (w[1] * h[2] - w[2] * h[1], w[2] * h[0] - w[0] * h[2], w[0] * h[1] - w[1] * h[0])
    return np.array([-cross[i] / J[i] - c * w[i] * abs(w[i]) for i in range(3)])


def rhs(t, x, u, d_amp=0.1, d_freq=0.5, drift=paper_f):
    return drift(x) + np.asarray(u) + d_amp * math.cos(d_freq * t)


def reference_run(x0, u, h, n_steps, integrator, n_sub=1):
    """Pure-Python Euler / RK4 of the paper plant, same arithmetic order as the C code."""
    x = np.array(x0, dtype=float)
    for k in range(n_steps):
        t, hs = k * h, h / n_sub
        for s in range(n_sub):
            ts = t + s * hs
            k1 = rhs(ts, x, u)
            if integrator == 0:
                x = x + hs * k1
                continue
            k2 = rhs(ts + hs / 2, x + hs / 2 * k1, u)
            k3 = rhs(ts + hs / 2, x + hs / 2 * k2, u)
            k4 = rhs(ts + hs, x + hs * k3, u)
            x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


# ---------------------------------------------------------------- FMU access

class Instance:
    """One fmpy low-level instance addressed by variable name, for either FMI version."""

    def __init__(self, fmu, md):
        self.fmu, self.md = fmu, md
        self.fmi3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.initialized = False

    def set(self, **values):
        reals = {k: v for k, v in values.items() if isinstance(v, float)}
        ints = {k: v for k, v in values.items() if isinstance(v, int)}
        if reals:
            (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(
                [self.vr[k] for k in reals], list(reals.values()))
        if ints:
            (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)(
                [self.vr[k] for k in ints], list(ints.values()))

    def get(self, *names) -> np.ndarray:
        getter = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        return np.array(getter([self.vr[n] for n in names]))

    def get_int(self, name) -> int:
        return (self.fmu.getInt32 if self.fmi3 else self.fmu.getInteger)([self.vr[name]])[0]

    def init(self, **start):
        if not self.fmi3:
            self.fmu.setupExperiment(startTime=0.0)
        self.set(**start)
        self.fmu.enterInitializationMode(**({"startTime": 0.0} if self.fmi3 else {}))
        self.fmu.exitInitializationMode()
        self.initialized = True

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)


@contextmanager
def instance(path: Path, tmp_path: Path, kind="cs", logger=None, logging_on=False):
    md = read_model_description(str(path))
    unzipdir = extract(str(path), unzipdir=str(tmp_path / f"unzip-{next(_ids)}"))
    fmi3 = md.fmiVersion.startswith("3")
    cls = {(False, "cs"): FMU2Slave, (False, "me"): FMU2Model,
           (True, "cs"): FMU3Slave, (True, "me"): FMU3Model}[fmi3, kind]
    iface = md.coSimulation if kind == "cs" else md.modelExchange
    fmu = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=iface.modelIdentifier,
              instanceName=f"test{next(_ids)}")
    callbacks = None
    if fmi3:
        fmu.instantiate(loggingOn=logging_on, **({"logMessage": logger} if logger else {}))
    else:
        if logger:
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
    inst = Instance(fmu, md)
    try:
        yield inst
    finally:
        try:
            if inst.initialized:
                fmu.terminate()
        finally:
            fmu.freeInstance()
            shutil.rmtree(unzipdir, ignore_errors=True)


# ---------------------------------------------------------------- build and description

@pytest.mark.parametrize("name", FMU_NAMES)
def test_validates(built, name):
    assert validate_fmu(str(built[name])) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_archive_layout(built, name):
    md = read_model_description(str(built[name]))
    platform = fmpy.platform if md.fmiVersion == "2.0" else fmpy.platform_tuple
    with zipfile.ZipFile(built[name]) as zf:
        names = set(zf.namelist())
    assert f"binaries/{platform}/{name}{fmpy.sharedLibraryExtension}" in names
    assert {"modelDescription.xml", "sources/common/model_core.c", "sources/common/model_config.h"} <= names


@pytest.mark.parametrize("name, states, params", [
    ("four_state_fmi2", ("x1", "x2", "x3", "x4"), ()),
    ("four_state_fmi3", ("x1", "x2", "x3", "x4"), ()),
    ("rigid_body_fmi2", ("w1", "w2", "w3"), ("J1", "J2", "J3", "c")),
    ("rigid_body_fmi3", ("w1", "w2", "w3"), ("J1", "J2", "J3", "c")),
    ("faulty_fmi2", ("x1", "x2", "x3", "x4"), ("fault_time", "fault_mode")),
])
def test_variables(built, name, states, params):
    md = read_model_description(str(built[name]))
    n = len(states)
    by_name = {v.name: v for v in md.modelVariables}
    assert md.coSimulation is not None and md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate
    assert (md.modelExchange is not None) == (not name.startswith("faulty"))
    for i, s in enumerate(states, 1):
        x, u, f, der = by_name[s], by_name[f"u{i}"], by_name[f"f{i}"], by_name[f"der({s})"]
        assert (x.valueReference, x.causality, x.initial, float(x.start)) == (i, "output", "exact", 0.0)
        assert (u.valueReference, u.causality, float(u.start)) == (20 + i, "input", 0.0)
        assert (f.valueReference, f.causality) == (30 + i, "output")
        assert der.valueReference == 10 + i and der.derivative is x
    assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in states]
    assert {o.variable.name for o in md.outputs} == {*states, *(f"f{i}" for i in range(1, n + 1))}
    expected = {"d_amp": 0.1, "d_freq": 0.5, "integrator": 1, "n_substeps": 1, "J1": 0.12, "J2": 0.09,
                "J3": 0.17, "c": 0.05, "fault_time": 1.0, "fault_mode": 0}
    for p in ("d_amp", "d_freq", "integrator", "n_substeps", *params):
        assert by_name[p].causality == "parameter"
        assert float(by_name[p].start) == expected[p]
    assert by_name["integrator"].type in ("Integer", "Int32")


def test_rebuild_skipped_when_up_to_date(built, tmp_path):
    path = built["four_state_fmi2"]
    before = path.stat().st_mtime_ns
    assert build_fmu("four_state_fmi2", path.parent) == path
    assert path.stat().st_mtime_ns == before


def test_missing_compiler_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        build_fmu("four_state_fmi2", tmp_path, cc="no-such-compiler-xyz", force=True)
    assert not list(tmp_path.iterdir())


def test_package_data_covers_sources():
    """A non-editable install ships every C source: the pyproject patterns must match them all."""
    pyproject = Path(fmus.__file__).parents[1] / "pyproject.toml"
    if not pyproject.is_file():
        pytest.skip("not running from a source checkout")
    patterns = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"]["fmus"]
    src = Path(fmus.__file__).parent / "src"
    for path in src.rglob("*"):
        if path.is_file():
            rel = path.relative_to(src.parent).as_posix()
            assert any(fnmatch(rel, p) and rel.count("/") == p.count("/") for p in patterns), rel


# ---------------------------------------------------------------- four-state plant

@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
@pytest.mark.parametrize("integrator, n_sub, n_steps", [(1, 1, 1000), (0, 1, 1000), (1, 3, 300)])
def test_cosimulation_matches_reference(built, tmp_path, name, integrator, n_sub, n_steps):
    h = 0.001
    with instance(built[name], tmp_path) as p:
        p.init(x1=X0[0], x2=X0[1], x3=X0[2], x4=X0[3], integrator=integrator, n_substeps=n_sub)
        p.set(**{f"u{i + 1}": U[i] for i in range(4)})
        for k in range(n_steps):
            p.step(k * h, h)
        x = p.get("x1", "x2", "x3", "x4")
        f = p.get("f1", "f2", "f3", "f4")
    ref = reference_run(X0, U, h, n_steps, integrator, n_sub)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f, paper_f(x), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_model_exchange_derivatives(built, tmp_path, name):
    t, x = 0.7, np.array([0.2, -1.3, 2.4, -0.6])
    with instance(built[name], tmp_path, kind="me") as p:
        p.init(x1=X0[0], x2=X0[1], x3=X0[2], x4=X0[3])
        fmu = p.fmu
        if p.fmi3:
            fmu.updateDiscreteStates()
        else:
            fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
        states = (c_double * 4)()
        fmu.getContinuousStates(states, 4)
        assert list(states) == list(X0)
        p.set(**{f"u{i + 1}": U[i] for i in range(4)})
        fmu.setTime(t)
        fmu.setContinuousStates((c_double * 4)(*x), 4)
        dx = (c_double * 4)()
        (fmu.getContinuousStateDerivatives if p.fmi3 else fmu.getDerivatives)(dx, 4)
        assert tuple(fmu.completedIntegratorStep()) == (False, False)
        np.testing.assert_allclose(list(dx), rhs(t, x, U), rtol=0, atol=1e-14)
        np.testing.assert_allclose(p.get(*(f"der(x{i})" for i in range(1, 5))), list(dx), rtol=0, atol=0)
        np.testing.assert_allclose(p.get("f1", "f2", "f3", "f4"), paper_f(x), rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_fmu_state_restores_everything(built, tmp_path, name):
    h, xs = 0.01, ("x1", "x2", "x3", "x4")
    with instance(built[name], tmp_path) as p:
        fmu = p.fmu
        # before initialisation: parameters and start values are part of the state
        state0 = fmu.getFMUState()
        p.set(d_amp=0.7, x1=9.0)
        fmu.setFMUState(state0)
        assert p.get("d_amp", "x1").tolist() == [0.1, 0.0]
        fmu.freeFMUState(state0)

        p.init(x1=X0[0], x2=X0[1], x3=X0[2], x4=X0[3])
        p.set(u1=0.5)
        for k in range(50):
            p.step(k * h, h)
        snap = fmu.getFMUState()
        blob = fmu.serializeFMUState(snap)
        saved = p.get(*xs, "u1")
        for k in range(50, 80):
            p.step(k * h, h)
        first = p.get(*xs)
        p.set(u1=-3.0)
        fmu.setFMUState(snap)
        assert p.get(*xs, "u1").tolist() == saved.tolist()
        for k in range(50, 80):
            p.step(k * h, h)
        assert p.get(*xs).tolist() == first.tolist()
        if p.fmi3:
            assert p.get("time")[0] == 79 * h + h   # t + H of the last step, not accumulated
        restored = fmu.deserializeFMUState(blob)
        fmu.setFMUState(restored)
        assert p.get(*xs, "u1").tolist() == saved.tolist()
        fmu.freeFMUState(snap)
        fmu.freeFMUState(restored)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_reset_returns_to_start_values(built, tmp_path, name):
    h = 0.01
    runs = []
    with instance(built[name], tmp_path) as p:
        for _ in range(2):
            p.init(x1=X0[0], x2=X0[1], x3=X0[2], x4=X0[3], d_amp=0.2)
            assert p.get("u1", "d_amp").tolist() == [0.0, 0.2]
            p.set(u1=U[0])
            for k in range(10):
                p.step(k * h, h)
            runs.append(p.get("x1", "x2", "x3", "x4").tolist())
            p.fmu.terminate()
            p.fmu.reset()
            p.initialized = False
            assert p.get("x1", "u1", "d_amp").tolist() == [0.0, 0.0, 0.1]
    assert runs[0] == runs[1] and runs[0] != list(X0)


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_illegal_settings_are_refused(built, tmp_path, name):
    with instance(built[name], tmp_path) as p:
        for bad in ({"integrator": 2}, {"n_substeps": 0}):
            with pytest.raises(FMICallException):
                p.set(**bad)
        assert (p.get_int("integrator"), p.get_int("n_substeps")) == (1, 1)
        p.init()
        with pytest.raises(FMICallException):   # fixed parameter after initialisation
            p.set(d_amp=1.0)
        with pytest.raises(FMICallException):
            p.step(0.0, 0.0)


def test_wrong_guid_is_refused(built, tmp_path):
    md = read_model_description(str(built["four_state_fmi2"]))
    unzipdir = extract(str(built["four_state_fmi2"]), unzipdir=str(tmp_path / "wrong-guid"))
    fmu = FMU2Slave(guid="{not-the-guid}", unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier)
    try:
        with pytest.raises(Exception, match="instantiate"):
            fmu.instantiate()
    finally:
        fmu.freeLibrary()
        shutil.rmtree(unzipdir)


# ---------------------------------------------------------------- rigid body

@pytest.mark.parametrize("name", ["rigid_body_fmi2", "rigid_body_fmi3"])
def test_rigid_body_conserves_energy_and_momentum(built, tmp_path, name):
    J, w0, h = np.array([0.12, 0.09, 0.17]), (0.3, 1.0, -0.5), 0.001
    with instance(built[name], tmp_path) as p:
        p.init(w1=w0[0], w2=w0[1], w3=w0[2], c=0.0, d_amp=0.0)
        np.testing.assert_allclose(p.get("f1", "f2", "f3"), rigid_f(w0, c=0.0), rtol=0, atol=1e-15)
        for k in range(2000):
            p.step(k * h, h)
        w = p.get("w1", "w2", "w3")
    energy = lambda v: 0.5 * float(np.sum(J * np.square(v)))
    momentum = lambda v: float(np.linalg.norm(J * np.asarray(v)))
    assert np.max(np.abs(w - np.array(w0))) > 0.05          # it really tumbled
    assert abs(energy(w) - energy(w0)) / energy(w0) < 1e-10
    assert abs(momentum(w) - momentum(w0)) / momentum(w0) < 1e-10


def test_rigid_body_damping_and_drift(built, tmp_path):
    w0 = (0.8, -0.4, 0.6)
    with instance(built["rigid_body_fmi2"], tmp_path) as p:
        p.init(w1=w0[0], w2=w0[1], w3=w0[2])
        np.testing.assert_allclose(p.get("f1", "f2", "f3"), rigid_f(w0), rtol=0, atol=1e-15)


def test_rigid_body_rejects_impossible_inertia(built, tmp_path):
    with instance(built["rigid_body_fmi2"], tmp_path) as p:
        with pytest.raises(FMICallException):
            p.init(J3=1.0)      # J3 > J1 + J2: no rigid body has this inertia


# ---------------------------------------------------------------- faulty plant

H, T_FAULT = 0.125, 0.5     # binary-exact: the fault triggers at step k = 4


@contextmanager
def faulty(built, tmp_path, mode, logging_on=False):
    log = []

    def logger(env, name, status, category, message):
        log.append((status, category.decode(), message.decode()))

    with instance(built["faulty_fmi2"], tmp_path, logger=logger, logging_on=logging_on) as p:
        p.init(x1=X0[0], x2=X0[1], x3=X0[2], x4=X0[3], fault_mode=mode, fault_time=T_FAULT)
        for k in range(4):
            p.step(k * H, H)
        yield p, log


def test_fault_mode_0_is_the_paper_plant(built, tmp_path):
    with faulty(built, tmp_path, 0) as (p, _):
        for k in range(4, 16):
            p.step(k * H, H)
        x = p.get("x1", "x2", "x3", "x4")
    np.testing.assert_allclose(x, reference_run(X0, (0.0,) * 4, H, 16, 1), rtol=0, atol=1e-12)


def test_fault_mode_1_discards(built, tmp_path):
    with faulty(built, tmp_path, 1, logging_on=True) as (p, log):
        before = p.get("x1", "x2", "x3", "x4")
        assert not p.fmu.getBooleanStatus(fmi2Terminated)
        with pytest.raises(FMICallException) as e:
            p.step(4 * H, H)
        assert e.value.status == 2   # fmi2Discard
        assert p.fmu.getBooleanStatus(fmi2Terminated)
        assert p.fmu.getRealStatus(fmi2LastSuccessfulTime) == 4 * H
        assert p.get("x1", "x2", "x3", "x4").tolist() == before.tolist()
    assert any(status == 2 and "fault_mode 1" in msg for status, _, msg in log)


@pytest.mark.parametrize("mode, status", [(2, 3), (3, 4)])
def test_fault_modes_2_and_3_error_and_fatal(built, tmp_path, mode, status):
    with faulty(built, tmp_path, mode) as (p, log):     # logging off: errors are still reported
        with pytest.raises(FMICallException) as e:
            p.step(4 * H, H)
        assert e.value.status == status
        with pytest.raises(FMICallException):
            p.step(5 * H, H)
    assert any(s == status and f"fault_mode {mode}" in msg for s, _, msg in log)


def test_fault_mode_4_nan_outputs(built, tmp_path):
    with faulty(built, tmp_path, 4) as (p, _):
        assert np.all(np.isfinite(p.get("x1", "x2", "x3", "x4")))
        p.step(4 * H, H)
        assert np.all(np.isnan(p.get("x1", "x2", "x3", "x4", "f1")))


CRASH_CHILD = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))    # no core file
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path, unzipdir = sys.argv[1], sys.argv[2]
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, unzipdir=unzipdir),
                    modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setInteger([vr["fault_mode"]], [5])
    fmu.setReal([vr["fault_time"]], [0.5])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(4):
        fmu.doStep(k * 0.125, 0.125)
    print("before fault ok", flush=True)
    fmu.doStep(4 * 0.125, 0.125)
    print("survived", flush=True)
""")


def test_fault_mode_5_kills_the_process(built, tmp_path):
    unzipdir = tmp_path / "crash"
    try:
        proc = subprocess.run([sys.executable, "-c", CRASH_CHILD, str(built["faulty_fmi2"]), str(unzipdir)],
                              capture_output=True, text=True, timeout=60, cwd=tmp_path,
                              env={**os.environ, "PYTHONFAULTHANDLER": ""})
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    assert "before fault ok" in proc.stdout, proc.stderr
    assert "survived" not in proc.stdout
    assert proc.returncode == -signal.SIGABRT, (proc.returncode, proc.stderr)
