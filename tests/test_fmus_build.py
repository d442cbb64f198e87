"""Build the project's own FMUs (fmus/) and check the four-state plant against independent references.

Every FMU is built once per session into a temporary folder (tests/conftest.py); instances are
always freed and extraction folders removed.
"""

from __future__ import annotations

import shutil
import tomllib
import zipfile
from ctypes import c_double
from fnmatch import fnmatch
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

import fmus
from fmus import FMU_NAMES, build_fmu
from tests.fmu_access import X0, U, paper_f, rhs, reference_run, instance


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
