"""The exported controller's C table of variables against its ``modelDescription.xml``, through fmpy.

``variables.c``'s ``GROUPS`` is generated from :meth:`ExportSpec.variables`
(:func:`fmus.export.generate.group_rows`), the list that also writes the
description.  For every input map (none, diagonal, full ``B``) and both FMI
versions the binary must answer exactly for the variables the description
lists: each one's start value (name, size and field of its row), each one's
set rule by causality and variability (its kind), the Booleans as Booleans,
and the references of groups the export leaves out (FMI 2.0 ``time``,
``input_scale`` or ``input_matrix_inverse`` by the map) as unknown.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmus.export import ExportSpec, export_fmu
from fmus.export.spec import N_GROUPS, VR_BASE
from lbkan_fmu import KAN
from lbkan_fmu.actuation import Actuation
from lbkan_fmu.controller import LawGains
from tests.fmu_access import instance

NET = KAN((2, 2), grid_size=2, spline_order=1)
MAPS = {
    "none": Actuation(2),
    "diag": Actuation(2, input_scale=(2.0, 0.5), input_offset=(0.25, -0.125), u_min=(-3.0, -1.5), u_max=(1.0, 2.5)),
    "full": Actuation(2, input_matrix=((2.0, 1.0), (0.0, 4.0)), u_min=(-2.0,), u_max=(5.0,),
                      adapt_saturated="continue"),
}
CASES = [(fmi, mode) for fmi in ("2.0", "3.0") for mode in MAPS]


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """``{(fmi, map): path}`` of one small Lb-KAN, distinct start values everywhere they are tunable."""
    d = tmp_path_factory.mktemp("c3-export")
    theta0 = np.linspace(-0.5, 0.7, NET.num_params)
    gains = LawGains(k_e=2.5, k_s=0.375, gamma=3.25, theta_bar=17.0)
    return {(fmi, mode): export_fmu(ExportSpec(NET, theta0, gains, 1e-3, fmi, name=f"c3_{mode}_{fmi[0]}",
                                               actuation=act, state_scale=(1.5, -2.0), state_offset=(0.5, 0.75)),
                                    d / f"c3_{mode}_{fmi[0]}.fmu")
            for fmi, mode in CASES for act in [MAPS[mode]]}


class Log:
    """The messages an instance logs, for either version's logger."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, *args):
        self.lines.append(args[-1].decode())

    def last(self) -> str:
        return self.lines[-1] if self.lines else ""


def _size(v) -> int:
    return int(np.prod([int(d.start) for d in v.dimensions])) if v.dimensions else 1


def _start(v) -> list:
    if v.start is None:
        return []
    words = str(v.start).split()
    return [w == "true" for w in words] if v.type == "Boolean" else [float(w) for w in words]


class Access:
    """Get and set by value reference in either version (fmpy raises on Error)."""

    def __init__(self, inst):
        self.fmu, self.v3 = inst.fmu, inst.fmi3

    def get(self, v, n):
        if v.type == "Boolean":
            return list(self.fmu.getBoolean([v.valueReference], **({"nValues": 1} if self.v3 else {})))
        if self.v3:
            return list(self.fmu.getFloat64([v.valueReference], nValues=n))
        return list(self.fmu.getReal([v.valueReference]))

    def get_real(self, vr):
        return (self.fmu.getFloat64([vr], nValues=1) if self.v3 else self.fmu.getReal([vr]))

    def set(self, v, values):
        if v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], values)
        elif self.v3:
            self.fmu.setFloat64([v.valueReference], values)
        else:
            self.fmu.setReal([v.valueReference], values)


def _init(inst):
    if inst.fmi3:
        inst.fmu.enterInitializationMode(startTime=0.0)
    else:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.initialized = True


@pytest.mark.parametrize("fmi, mode", CASES)
def test_every_listed_variable_reads_its_start_value(exports, tmp_path, fmi, mode):
    md = read_model_description(str(exports[fmi, mode]))
    names = {v.name.split("[")[0] for v in md.modelVariables}
    assert ("input_scale" in names) == (mode != "full") and ("input_matrix_inverse" in names) == (mode == "full")
    assert ("time" in names) == (fmi == "3.0")
    log = Log()
    with instance(exports[fmi, mode], tmp_path, logger=log, logging_on=True) as inst:
        fmu = Access(inst)
        checked = 0
        for v in md.modelVariables:
            start = _start(v)
            got = fmu.get(v, _size(v))
            assert len(got) == _size(v), v.name
            if start:
                assert got == start, v.name
                checked += 1
        assert checked == sum(1 for v in md.modelVariables if v.start is not None) > 10
        assert log.lines == []


@pytest.mark.parametrize("fmi, mode", CASES)
def test_references_outside_the_description_are_unknown(exports, tmp_path, fmi, mode):
    md = read_model_description(str(exports[fmi, mode]))
    listed = {v.valueReference for v in md.modelVariables}
    candidates = {VR_BASE * g for g in range(N_GROUPS)} | {vr + 1 for vr in listed} | {VR_BASE * N_GROUPS}
    unknown = sorted(candidates - listed)
    absent = {"2.0": [0], "3.0": []}[fmi] + [VR_BASE * (21 if mode != "full" else 14)]
    assert set(absent) <= set(unknown)
    log = Log()
    with instance(exports[fmi, mode], tmp_path, logger=log) as inst:
        fmu = Access(inst)
        for vr in unknown:
            with pytest.raises(FMICallException):
                fmu.get_real(vr)
            assert log.last().endswith(f"unknown value reference {vr}."), (vr, log.last())
        reals = [v for v in md.modelVariables if v.type != "Boolean"]
        with pytest.raises(FMICallException):
            fmu.fmu.getBoolean([reals[0].valueReference], **({"nValues": 1} if inst.fmi3 else {}))
        assert log.last() == f"get Boolean: unknown value reference {reals[0].valueReference}."


@pytest.mark.parametrize("fmi, mode", CASES)
def test_each_variable_is_set_by_the_rule_of_its_causality(exports, tmp_path, fmi, mode):
    """In Step Mode: inputs and tunable parameters take a value, fixed parameters are refused by mode,
    outputs, locals and time as calculated."""
    md = read_model_description(str(exports[fmi, mode]))
    log = Log()
    with instance(exports[fmi, mode], tmp_path, logger=log) as inst:
        _init(inst)
        fmu = Access(inst)
        for v in md.modelVariables:
            group = v.name.split("[")[0]
            values = _start(v) or [0.0] * _size(v)
            if v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable"):
                fmu.set(v, values)
                assert fmu.get(v, _size(v)) == values, v.name
                continue
            with pytest.raises(FMICallException):
                fmu.set(v, values)
            if v.causality == "parameter":
                assert v.variability == "fixed"
                assert log.last() == f"{group} must not be called in Step Mode.", v.name
            else:
                assert v.causality in ("output", "local", "independent")
                assert log.last() == f"Variable {group} (vr {v.valueReference}) is calculated and cannot be set."
