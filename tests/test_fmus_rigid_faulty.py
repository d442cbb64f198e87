"""The project's rigid-body and faulty FMUs: conservation, damping, refused settings, and every fault mode
(discard, error, fatal, NaN outputs, a killed process)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from contextlib import contextmanager

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

from tests.fmu_access import X0, rigid_f, reference_run, instance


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
