"""Masters the project did not write run the exported controller (FMI 2.0): libcosim (OSP) and fmpy's SSP.

Both are Jacobi masters: every FMU steps from the same communication point
and outputs reach inputs at the end of the step, so the plant holds the
``u`` of the previous step (one step of delay), and the controller's ``u`` is
read after its ``doStep`` (with ``θ̂_{k+1}``).  fmpy's ``simulate_ssp`` also
hands the controller the plant's outputs and the reference through
connectors that start at 0 and are updated after each step.  Each test
checks rms_e within 5 % of our run of the same seed, and explains the
difference by re-running the same loop in that master's order with our own
plant and fmpy's slave: the trajectories agree.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.config import scenario as sc
from cosim.run.export_controller import export_controller
from cosim.run.build import setup
from cosim.run.runner import execute
from fmus.export.ssp import X0_RESOURCE, LoopPlant, write_ssp

DURATION, H = 20.0, 1e-3
X, U = ["x1", "x2", "x3", "x4"], ["u1", "u2", "u3", "u4"]

LIBCOSIM = """
import json, sys
import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

log_output_level(CosimLogLevel.WARNING)
cfg = json.loads(open(sys.argv[1]).read())
ex = CosimExecution.from_step_size(step_size=round(cfg["h"] * 1e9))          # nanoseconds
ctrl = ex.add_local_slave(CosimLocalSlave(fmu_path=cfg["controller"], instance_name="controller"))
plant = ex.add_local_slave(CosimLocalSlave(fmu_path=cfg["plant"], instance_name="plant"))
vr = {i: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for i in (ctrl, plant)}
n = len(cfg["x0"])
for i in range(n):
    ex.connect_real_variables(plant, vr[plant][f"x{i + 1}"], ctrl, vr[ctrl][f"x[{i + 1}]"])
    ex.connect_real_variables(ctrl, vr[ctrl][f"u[{i + 1}]"], plant, vr[plant][f"u{i + 1}"])
    ex.real_initial_value(plant, vr[plant][f"x{i + 1}"], cfg["x0"][i])
reference = CosimManipulator.create_override()          # xd, xd_dot: set before every step
ex.add_manipulator(reference)
last = CosimObserver.create_last_value()
ex.add_observer(last)
a, b, c = (np.array(cfg[k]) for k in "abc")
ref_vrs = [vr[ctrl][f"{g}[{i + 1}]"] for g in ("xd", "xd_dot") for i in range(n)]
x_vrs = [vr[plant][f"x{i + 1}"] for i in range(n)]
xs = [list(cfg["x0"])]
for k in range(cfg["steps"]):
    t = k * cfg["h"]
    reference.slave_real_values(ctrl, ref_vrs, list(a * np.sin(b * t + c)) + list(a * b * np.cos(b * t + c)))
    ex.step(1)
    xs.append(last.last_real_values(plant, x_vrs))
open(cfg["out"], "w").write(json.dumps(xs))
"""


@pytest.fixture(scope="module")
def loop(fmu_dir, tmp_path_factory):
    """Our run (Python controller, built-in plant) of the paper scenario, seed 0, and the FMUs for the others."""
    scen = sc.Scenario().replace(run__duration=DURATION)
    ours, _, _, s = execute(scen, 0)
    d = tmp_path_factory.mktemp("masters")
    fmu, _ = export_controller(scen, d / "Controller.fmu", "lbkan", 0)
    return dict(scen=scen, ours=ours, x0=np.array(s.x0), ref=s.reference, fmu=fmu, plant=fmu_dir["four_state_fmi2"],
                dir=d)


def _rms_e(x, ref) -> float:
    """Our metric (left sum over k = 0 … N−1) of the states x_k at t_k = k h."""
    xd = np.array([ref(k * H)[0].copy() for k in range(len(x))])   # the reference reuses its arrays
    return float(np.sqrt(np.mean(np.sum((x - xd) ** 2, axis=1))))


class _Slave:
    def __init__(self, path):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName="controller")
        self.f.instantiate()
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()

    def vrs(self, *groups):
        return [self.vr[f"{g}[{i + 1}]"] for g in groups for i in range(4)]


def _jacobi(loop, connectors_from_zero: bool) -> np.ndarray:
    """x_0 … x_N of our plant with the FMU in a Jacobi master's order (module docstring).

    ``connectors_from_zero``: fmpy.ssp (inputs 0 at the first step, the
    reference through a connector, one step late); else libcosim (inputs
    from the initialisation, the reference set before each step).
    """
    s = setup(loop["scen"], 0)
    c = _Slave(loop["fmu"])
    x = s.plant.reset(loop["x0"]).copy()
    if not connectors_from_zero:
        c.f.setReal(c.vrs("x"), list(x))
    c.f.exitInitializationMode()
    u_prev = np.zeros(4) if connectors_from_zero else np.array(c.f.getReal(c.vrs("u")))
    seen = np.zeros(12)
    xs, t = [x], 0.0
    for k in range(loop["scen"].run.n_steps):
        t = t + H if connectors_from_zero else k * H      # fmpy.ssp accumulates its time
        t_k = t - H if connectors_from_zero else t
        xd, xd_dot = (a.copy() for a in s.reference(t_k))
        inputs = seen if connectors_from_zero else np.concatenate([x, xd, xd_dot])
        c.f.setReal(c.vrs("x", "xd", "xd_dot"), list(inputs))
        c.f.doStep(t_k, H)
        u = np.array(c.f.getReal(c.vrs("u")))
        x = s.plant.step(t_k, H, u_prev).copy()
        seen = np.concatenate([x, xd, xd_dot])
        u_prev = u
        xs.append(x)
    return np.array(xs)


@pytest.mark.slow
def test_libcosim_runs_the_controller(loop, tmp_path):
    pytest.importorskip("libcosimpy")
    r, n = loop["ref"], loop["scen"].run.n_steps
    cfg = dict(controller=str(loop["fmu"]), plant=str(loop["plant"]), h=H, steps=n, x0=loop["x0"].tolist(),
               a=r.a.tolist(), b=r.b.tolist(), c=r.c.tolist(), out=str(tmp_path / "x.json"))
    (tmp_path / "cfg.json").write_text(json.dumps(cfg))
    (tmp_path / "run_libcosim.py").write_text(LIBCOSIM)
    # A crash inside libcosim must not take pytest down: its own process.
    res = subprocess.run([sys.executable, str(tmp_path / "run_libcosim.py"), str(tmp_path / "cfg.json")],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    x = np.array(json.loads((tmp_path / "x.json").read_text()))
    assert x.shape == (n + 1, 4)
    rms = _rms_e(x[:n], r)
    assert rms == pytest.approx(loop["ours"]["rms_e"], rel=0.05)
    assert np.abs(x - _jacobi(loop, connectors_from_zero=False)).max() <= 1e-4   # the ordering explains it


@pytest.mark.slow
def test_fmpy_ssp_runs_the_controller(loop):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    ssp = write_ssp(loop["dir"] / "loop.ssp", loop["fmu"], LoopPlant(loop["plant"], U, X, loop["x0"]), DURATION)
    r = loop["ref"]
    inputs = {}
    for i in range(4):
        inputs[f"xd[{i + 1}]"] = lambda t, i=i: r.a[i] * np.sin(r.b[i] * t + r.c[i])
        inputs[f"xd_dot[{i + 1}]"] = lambda t, i=i: r.a[i] * r.b[i] * np.cos(r.b[i] * t + r.c[i])
    # fmpy applies a parameter set only when handed one; the SSP binds the same file to the plant.
    res = simulate_ssp(str(ssp), stop_time=DURATION, step_size=H, parameter_set=read_ssv(str(ssp), X0_RESOURCE),
                       input=inputs)
    x = np.vstack([loop["x0"], np.column_stack([res[f"plant.{s}"] for s in X])])
    n = loop["scen"].run.n_steps
    assert len(res) == n
    assert _rms_e(x[:n], r) == pytest.approx(loop["ours"]["rms_e"], rel=0.05)
    assert np.abs(x - _jacobi(loop, connectors_from_zero=True)).max() <= 1e-9
