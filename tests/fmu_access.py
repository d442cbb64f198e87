"""Independent references (the paper plant, the rigid body; pure-Python Euler and RK4), fmpy
low-level access by variable name, shared by the tests of the project's own FMUs, and where the
tests find the third-party Reference FMUs (:func:`reference_fmus`)."""

from __future__ import annotations

import math
import os
import shutil
from contextlib import contextmanager
from itertools import count
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Model, FMU3Slave


ROOT = Path(__file__).resolve().parents[1]
# The folder beside the clone that the project's machines share; LBKAN_FMU_DIR comes first.
SHARED_REFERENCE_FMUS = ROOT.parent / "shared" / "fmus" / "reference-fmus"
X0 = (1.0, -2.0, 0.5, 3.0)
U = (0.3, -0.7, 1.1, -0.2)
_ids = count()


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


# ---------------------------------------------------------------- the Reference FMUs

class ReferenceFMUs:
    """Where the Modelica Reference FMUs are: ``folder`` (None when absent) and, if absent, ``reason``."""

    def __init__(self, folder: Path | None, reason: str):
        self.folder, self.reason = folder, reason

    def skipif(self):
        """The ``pytest`` mark skipping a test (or, as ``pytestmark``, a module) when they are absent."""
        import pytest

        return pytest.mark.skipif(self.folder is None, reason=self.reason)


def reference_fmus(*needed: str, environ=None, shared: Path = SHARED_REFERENCE_FMUS) -> ReferenceFMUs:
    """The folder holding the Reference FMUs' ``fmi2/`` and ``fmi3/`` folders, for every test that runs them.

    Taken from ``$LBKAN_FMU_DIR`` (the CLI's meaning: the folder a scenario's
    relative ``[plant] fmu``, e.g. ``fmi3/StateSpace.fmu``, is found in), else
    from ``../shared/fmus/reference-fmus`` beside the clone: the first of the
    two that holds every path of ``needed`` (default ``fmi2`` and ``fmi3``).
    Neither: ``folder`` None and a reason naming both places.
    """
    environ = os.environ if environ is None else environ
    needed = needed or ("fmi2", "fmi3")
    env = environ.get("LBKAN_FMU_DIR") or None
    candidates = ([Path(env)] if env else []) + [Path(shared)]
    for folder in candidates:
        if all((folder / n).exists() for n in needed):
            return ReferenceFMUs(folder, "")
    what = ", ".join(needed)
    at_env = f"LBKAN_FMU_DIR={env}" if env else "LBKAN_FMU_DIR (not set)"
    return ReferenceFMUs(None, f"Reference FMUs ({what}) found neither in {at_env} nor in {shared}: "
                               f"set LBKAN_FMU_DIR to a folder holding the Reference FMUs' fmi2/ and fmi3/")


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
