"""The exported controller FMU applies the input map, the actuator limits and the freeze rule as the Python run does.

Each case runs 20 s of the built-in plant twice with the same seed: the
Python controller behind :class:`lbkan_fmu.actuation_kernels.ActuatedController`
(what ``lbkan-fmu run`` does with ``[plant] u_min`` …) and the FMU exported
from that scenario (``[controller] kind = "fmu"``).  The limits bind on
hundreds to thousands of samples, ``θ̄ = 1000`` is never reached, and the recorded
``u``, ``x``, ``v`` and clipped channels must agree to 1e-10 (they agree bit
for bit).  Independent of the Python side: with a full ``B`` under
``freeze``, ``‖θ̂‖`` does not move on a step where any channel was clipped,
and ``continue`` gives another run than ``freeze``.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.config import scenario as sc
from cosim.run.companions import companion_arrays
from cosim.run.export_controller import export_controller
from cosim.run.runner import execute
from lbkan_fmu.errors import ConfigError

NEVER = 1000.0
LIMITS = dict(plant__u_min=[-6.0], plant__u_max=[6.0])
DIAG = dict(plant__input_scale=[1.2, 0.8, 1.0, 1.5], plant__input_offset=[0.05, 0.0, -0.05, 0.0])
B = [[1.0, 0.2, 0.0, 0.0], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], [0.1, 0.0, 0.0, 1.0]]
CASES = {
    "diagonal": (dict(**LIMITS, **DIAG), "2.0"),
    "full": (dict(**LIMITS, plant__input_matrix=B), "3.0"),
    # continue winds θ̂ up to θ̄ with limits that bind as often as above; these bind in the transients
    "continue": (dict(plant__u_min=[-20.0], plant__u_max=[20.0], **DIAG, plant__adapt_saturated="continue"), "2.0"),
}


def _scenario(duration=20.0, **plant) -> sc.Scenario:
    return sc.Scenario().replace(run__duration=duration, run__record_every=1, controller__theta_bar=NEVER, **plant)


def _arrays(rec) -> dict:
    return {**rec.arrays(), **companion_arrays(rec)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Per case: (scenario, Python summary and arrays, FMU path, FMU summary and arrays)."""
    out = {}
    for name, (plant, fmi) in CASES.items():
        scen = _scenario(**plant)
        py, rec_py, out_py, _ = execute(scen, 0)
        path, _ = export_controller(scen, tmp_path_factory.mktemp(name) / f"{name}.fmu", "lbkan", 0,
                                    fmi_version=fmi)
        fm, rec_fm, out_fm, _ = execute(scen.replace(controller__kind="fmu", controller__fmu=str(path)), 0)
        assert out_py.status == out_fm.status == "truncated" and out_fm.steps == scen.run.n_steps
        out[name] = scen, py, _arrays(rec_py), path, fm, _arrays(rec_fm)
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_the_fmu_run_is_the_python_run(case, runs):
    scen, py, a, _, fm, b = runs[case]
    assert py["loop"] == fm["loop"] == "generic"
    assert py["theta_norm_max"] < NEVER / 10
    n = scen.run.n_steps
    assert 300 < py["clipped_samples"] < n / 2, "the limits must bind often, not always"
    assert fm["clipped_samples"] == py["clipped_samples"] and fm["clipped_per_input"] == py["clipped_per_input"]
    for key in ("u", "x", "v", "phi_hat", "theta_norm"):
        assert np.abs(a[key] - b[key]).max() <= 1e-10, key
    assert np.array_equal(a["clipped"], b["clipped"])
    lo, hi = scen.plant.actuation().params.lo, scen.plant.actuation().params.hi
    assert np.all((b["u"] >= lo) & (b["u"] <= hi))
    assert np.all(((b["u"] == lo) | (b["u"] == hi))[b["clipped"]])        # a clipped channel sits at a limit
    assert fm["rms_e"] == pytest.approx(py["rms_e"], rel=1e-12)


def test_a_full_input_matrix_pauses_the_update_while_clipped(runs):
    """Independent of the Python side: ‖θ̂‖ after a step with any clipped channel is the one before it."""
    _, _, _, _, _, b = runs["full"]
    clipped, moved = b["clipped"].any(axis=1)[1:], np.diff(b["theta_norm"]) != 0.0
    assert clipped.sum() > 1000 and not (clipped & moved).any()
    assert moved[~clipped].mean() > 0.9          # and it adapts otherwise
    u_map = b["v"] @ np.linalg.inv(np.array(B)).T        # u = B⁻¹ v where no channel was clipped
    free = ~b["clipped"].any(axis=1)
    assert np.abs(u_map[free] - b["u"][free]).max() <= 1e-12


def test_continue_is_not_freeze(runs):
    """The rule matters: the same scenario under freeze leaves the continue run (so the FMU honours it)."""
    scen, _, a, path, _, _ = runs["continue"]
    frozen = scen.replace(plant__adapt_saturated="freeze", controller__kind="fmu", controller__fmu=str(path),
                          run__duration=5.0)
    _, rec, _, s = execute(frozen, 0)
    assert s.controller.inner._b is None            # execute freed the controller FMU's instance
    py, rec_py, _, _ = execute(frozen.replace(controller__kind="lbkan"), 0)
    u, u_cont, u_py = rec.arrays()["u"], a["u"][:len(rec.arrays()["u"])], rec_py.arrays()["u"]
    assert np.abs(u - u_py).max() <= 1e-10            # the FMU's freeze_saturated was set from the scenario
    assert np.abs(u - u_cont).max() > 1e-6


def test_the_scenario_is_the_fmus_default(runs):
    """Another master sees the scenario's map and limits as the start values; no adapter needed."""
    _, _, _, path, _, _ = runs["diagonal"]
    md = read_model_description(str(path))
    start = {v.name: v.start for v in md.modelVariables}
    assert [float(start[f"u_min[{i}]"]) for i in range(1, 5)] == [-6.0] * 4
    assert [float(start[f"input_scale[{i}]"]) for i in range(1, 5)] == [1.2, 0.8, 1.0, 1.5]
    assert start["freeze_saturated"] in ("true", True)
    assert "input_matrix_inverse[1,1]" not in start
    full = {v.name: v for v in read_model_description(str(runs["full"][3])).modelVariables}
    assert "input_scale" not in full and [int(d.start) for d in full["input_matrix_inverse"].dimensions] == [4, 4]


def test_nan_is_never_clipped_and_the_limit_itself_is_not_a_clip(runs):
    _, _, _, path, _, _ = runs["diagonal"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    names = lambda g: [vr[f"{g}[{i}]"] for i in range(1, 5)]
    get = lambda g: np.array(fmu.getReal(names(g)))
    fmu.setReal(names("x"), [0.1, 0.2, 0.3, 0.4])
    v = get("v")
    assert np.abs(0.8 * v[1]) < 6.0
    fmu.setReal(names("u_max")[1:2], [0.8 * v[1] + 0.0])       # channel 2's limit at its mapped value exactly
    u, clipped = get("u"), get("clipped")
    assert u[1] == 0.8 * v[1] and clipped[1] == 0.0
    fmu.setReal(names("u_max")[1:2], [np.nextafter(0.8 * v[1], -np.inf)])      # one ulp below: clipped
    assert get("clipped")[1] == 1.0
    held = get("u")
    fmu.setReal(names("x"), [np.nan, 0.0, 0.0, 0.0])
    u = get("u")
    # a NaN input is never passed on (issue 29 item 13): u keeps its last finite value, the doStep is discarded
    assert np.isfinite(u).all() and np.array_equal(u, held)
    fmu.terminate()
    fmu.freeInstance()


def test_a_mismatched_input_matrix_is_a_one_line_error(runs):
    scen, _, _, path, _, _ = runs["full"]
    other = scen.replace(plant__input_matrix=np.eye(4).tolist(), controller__kind="fmu", controller__fmu=str(path),
                         run__duration=0.01)
    with pytest.raises(ConfigError, match="input_matrix_inverse is not the scenario's"):
        execute(other, 0)
    diagonal = _scenario(0.01, **LIMITS, **DIAG).replace(controller__kind="fmu", controller__fmu=str(path))
    with pytest.raises(ConfigError, match="exported with a full input_matrix"):
        execute(diagonal, 0)


def test_lbkan_fmu_run_with_the_controller_fmu(runs, tmp_path):
    """Through the CLI (the run goes to a child process, as with an FMU plant): the same clips as in-process."""
    import json
    import subprocess
    import sys

    scen, _, _, path, _, _ = runs["full"]
    one = scen.replace(controller__kind="fmu", controller__fmu=str(path), run__duration=1.0)
    (tmp_path / "s.toml").write_text(sc.dumps(one), encoding="utf-8")
    res = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(tmp_path / "s.toml"), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    ref, *_ = execute(one.replace(controller__kind="lbkan"), 0)
    assert summary["clipped_samples"] == ref["clipped_samples"] > 0
    assert summary["rms_e"] == pytest.approx(ref["rms_e"], rel=1e-12)
