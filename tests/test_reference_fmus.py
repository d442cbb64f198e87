"""Third-party FMUs: the Modelica Reference FMUs through the scenarios in scenarios/reference-fmus/.

Each check is against an independent reference: fmpy's own ``simulate_fmu``
(co-simulation: the same FMU stepped by fmpy; model exchange: CVode at a
tight tolerance), an exact solution, or a numpy model of the FMU's own
integration scheme.  The FMUs come from ``$LBKAN_FMU_DIR`` or
``../shared/fmus/reference-fmus`` (tests/fmu_access.py: :func:`reference_fmus`);
skipped, naming both, when neither holds them.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = reference_fmus()
FMU_DIR = REFERENCE.folder
SCEN = ROOT / "scenarios" / "reference-fmus"
pytestmark = REFERENCE.skipif()


def load(name: str, **overrides):
    from cosim.config import scenario as sc

    scen = sc.load(SCEN / f"{name}.toml", fmu_dir=FMU_DIR)
    return scen.replace(**overrides) if overrides else scen


def observed_run(scen):
    """The scenario's objects (``runner.setup``) through the master with the observe recorder.

    Returns ``(outcome, {label: series}, setup, trajectory)``.
    """
    from cosim.loop.master import simulate
    from cosim.loop.outputs import OutputsObserver
    from cosim.run.build import setup
    from tests.mocks import TrajectoryObserver

    r = scen.run
    s = setup(scen, 0)
    obs, traj = OutputsObserver(s.plant, r.n_steps, r.record_every), TrajectoryObserver()
    try:
        outcome = simulate(s.plant, s.controller, s.reference, r.t0, r.step, r.n_steps, [obs, traj], s.x0)
    finally:
        s.plant.close()
    return outcome, obs.arrays(), s, traj


def fmpy_run(scen, solver=None):
    import fmpy

    p = scen.plant
    kw = dict(fmi_type="CoSimulation" if p.interface == "cs" else "ModelExchange", start_time=scen.run.t0,
              stop_time=scen.run.t0 + scen.run.n_steps * scen.run.step, output_interval=scen.run.step,
              output=list(p.observe))
    if p.interface == "cs":
        kw["step_size"] = scen.run.step
    else:
        kw.update(solver=solver or "CVode", relative_tolerance=1e-12)
    return fmpy.simulate_fmu(p.fmu, **kw)


# ---------------------------------------------------------------- VanDerPol and Dahlquist


@pytest.mark.parametrize("model", ["vanderpol", "dahlquist"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_co_simulation_equals_fmpy_exactly(model, fmi):
    scen = load(f"{model}_fmi{fmi}_cs")
    outcome, obs, s, _ = observed_run(scen)
    assert outcome.status == "truncated" and s.x0_source == "fmu"
    ref = fmpy_run(scen)
    for name in scen.plant.observe:
        ours = obs[name]
        assert ours.size == scen.run.n_steps
        assert np.array_equal(ours, ref[name][:ours.size]), name


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_vanderpol_within_rk4_error_of_cvode(fmi):
    scen = load(f"vanderpol_fmi{fmi}_me")
    _, obs, _, _ = observed_run(scen)
    ref = fmpy_run(scen)
    worst = max(np.max(np.abs(obs[n] - ref[n][:obs[n].size])) for n in ("x0", "x1"))
    # classical RK4 at h = 0.01 on mu = 1: global error O(h^4) ~ 1e-8 over 10 s
    assert worst < 1e-6, worst


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_dahlquist_against_the_exact_solution(fmi):
    scen = load(f"dahlquist_fmi{fmi}_me")
    _, obs, _, _ = observed_run(scen)
    t = scen.run.t0 + scen.run.step * np.arange(obs["x"].size)
    exact = np.exp(-t)                    # x' = -k x, k = 1, x(0) = 1
    h = scen.run.step
    # RK4's amplification (1 - h + h²/2 - h³/6 + h⁴/24)^k versus e^{-hk}: relative error ≤ k h^5 / 120
    rel = np.abs(obs["x"] / exact - 1)
    assert np.all(rel <= np.arange(t.size) * h**5 / 120 * 1.01 + 1e-15), rel.max()
    assert rel[-1] > 0                    # the master's own RK4, not an exact copy of the solution


# ---------------------------------------------------------------- BouncingBall


def bounce_times(h0=1.0, g=9.81, e=0.7, v_min=0.1, t_end=3.0):
    t = math.sqrt(2 * h0 / g)
    v = g * t
    out = []
    while t <= t_end:
        out.append(t)
        v *= e
        if v < v_min:
            break
        t += 2 * v / g
    return out


@pytest.mark.parametrize("fmi", [2, 3])
def test_bouncing_ball_events_located(fmi):
    scen = load(f"bouncingball_fmi{fmi}_me")
    outcome, obs, s, _ = observed_run(scen)
    assert outcome.status == "truncated"
    located = s.plant.event_times
    analytic = bounce_times()
    assert len(located) == len(analytic), (located, analytic)
    assert np.max(np.abs(np.array(located) - analytic)) <= 1e-6
    assert np.min(obs["h"]) >= -1e-6


# ---------------------------------------------------------------- Stair, StateSpace, Feedthrough


def cli(*args, env_dir=True):
    import os

    env = {**os.environ, "LBKAN_FMU_DIR": str(FMU_DIR)} if env_dir else dict(os.environ)
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=300)


@pytest.mark.parametrize("fmi", [2, 3])
def test_stair_ends_terminated_when_the_fmu_asks(fmi, tmp_path):
    scen = load(f"stair_fmi{fmi}")
    ref = fmpy_run(scen)      # fmpy stops where the FMU asks
    out = tmp_path / "run"
    res = cli("run", str(SCEN / f"stair_fmi{fmi}.toml"), "--out", str(out))
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated"
    assert summary["t_end"] == pytest.approx(ref["time"][-1], abs=1e-9)
    ts = np.load(out / "timeseries.npz")
    # every step's sample and the state the FMU reached (issue 29 item 22)
    assert ts["t"].size == summary["steps"] + 1 and ts["t"][-1] == pytest.approx(summary["t_end"], abs=1e-12)
    assert summary["t_last_good"] == summary["t_end"]


def test_statespace_observe_only_matches_numpy_euler():
    """StateSpace's co-simulation is forward Euler at its FIXED_SOLVER_STEP = 1e-3 (its sources):
    the numpy model with that scheme, in the FMU's order of operations, matches to rounding."""
    scen = load("statespace_fmi3_observe")
    outcome, _, s, traj = observed_run(scen)
    assert outcome.status == "truncated" and s.x0_source == "fmu"
    sv = scen.plant.start_values
    A, B = np.array(sv["A"]), np.array(sv["B"])
    u = np.array(scen.controller.u_const)
    x = np.zeros(3)          # the FMU's own x(0)
    per = round(scen.run.step / 1e-3)
    xs = []
    for k in range(scen.run.n_steps):
        xs.append(x.copy())
        for _ in range(per):
            dx = np.array([sum(A[i, j] * x[j] for j in range(3)) for i in range(3)])
            dx = np.array([dx[i] + sum(B[i, j] * u[j] for j in range(3)) for i in range(3)])
            x = x + 1e-3 * dx
    err = np.max(np.abs(np.array(traj.x) - np.array(xs)))
    assert err <= 1e-12, err
    assert np.array_equal(np.array(traj.u), np.tile(u, (len(xs), 1)))


FEED = {"Float64_continuous_input": 2.5, "Float64_discrete_input": -3.25, "Int32_input": -7,
        "Boolean_input": 1.0}
FEED3 = {**FEED, "Float32_continuous_input": 1.5, "Float32_discrete_input": -0.75, "Int8_input": -5,
         "UInt8_input": 200, "Int16_input": -300, "UInt16_input": 60000, "UInt32_input": 4_000_000_000,
         "Int64_input": -(2**40), "UInt64_input": 2**50}


@pytest.mark.parametrize("fmi", [2, 3])
def test_feedthrough_constant_inputs_of_every_type_come_back(fmi):
    from cosim.loop.master import simulate
    from cosim.loop.outputs import OutputsObserver
    from cosim.loop.reference import Sinusoid
    from cosim.config.scenario import ReferenceConfig
    from lbkan_fmu.constant import ConstantInput
    from plants.fmu.plant import FMUPlant, FMUPlantOptions

    values = FEED if fmi == 2 else FEED3
    ins = list(values)
    outs = [n.replace("_input", "_output") for n in ins]
    plant = FMUPlant(FMU_DIR / f"fmi{fmi}" / "Feedthrough.fmu", ins, (),
                     options=FMUPlantOptions(kind="cs", observe=outs))
    ctrl = ConstantInput(0, list(values.values()))
    ref = Sinusoid.draw(ReferenceConfig(), 0, np.random.default_rng(0))
    obs = OutputsObserver(plant, 20, 1)
    try:
        out = simulate(plant, ctrl, ref, 0.0, 0.01, 20, [obs])
    finally:
        plant.close()
    assert out.status == "truncated"
    got = obs.arrays()
    for i, o in zip(ins, outs):
        series = got[o][1:]       # the first sample is before any step: the outputs' initial values
        want = bool(values[i]) if "Boolean" in i else values[i]
        assert np.all(series == want), (o, series[:3], want)
        if "Int" in i:
            assert series.dtype.kind in "iu"      # integers are recorded as integers
