"""The exported controller FMU in our own master reproduces the Python controller's run of the same seed (SPEC §7.1).

One 100-s run per required case: the built-in plant and the project's
paper-plant FMU, each with a ``θ̄`` the run never reaches (``max |Δu|, |Δx|
≤ 1e-10``) and with the paper's ``θ̄ = 5`` (``rms_e``, ``rms_f`` within 1e-3
relative; within 1e-8 until the projection first acts, within 1e-4 over the first 10 s).
On the ball the projection switches on ``‖θ̂‖² ≥ θ̄²``, which the Python step sums in the order
the CPU's vector width gives (a reassociated reduction, :data:`lbkan_fmu.jit.vector_kernel`) and
the FMU's C in index order: when both sums are within an ulp of ``θ̄²`` the two can switch a step
apart, a jump of ~1e-5 in ``u`` (seen on an AVX-512 CPU at t = 0.196 s, the ball's first contact:
6.6e-6, at most 1.6e-5 over 10 s; on the CPUs of the CI runs before, the two switched on the same
steps and agreed within 1e-8 over 10 s).  The reference is always the Python
controller (:class:`lbkan_fmu.controller.LyapunovController`) on the same
plant, seed and scenario; the FMU is exported from that scenario and seed by
:func:`cosim.run.export_controller.export_controller`, which draws ``θ̂(0)`` as ``run`` does.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.run.export_controller import export_controller
from cosim.run.runner import execute

NEVER = 1000.0      # the paper run's ‖θ̂‖ peaks near 6.5 without the ball
PAPER_PLANT = dict(kind="fmu", interface="cs", inputs=["u1", "u2", "u3", "u4"], states=["x1", "x2", "x3", "x4"],
                   drift=["f1", "f2", "f3", "f4"])


def _scenario(duration: float, theta_bar: float, plant_fmu=None) -> sc.Scenario:
    scen = sc.Scenario().replace(run__duration=duration, run__record_every=1, controller__theta_bar=theta_bar)
    if plant_fmu is not None:
        scen = scen.replace(plant={**sc.to_dict(scen)["plant"], **PAPER_PLANT, "fmu": str(plant_fmu)})
    return scen


def _both(scen: sc.Scenario, tmp_path, seed=0, fmi="2.0", kind="lbkan"):
    """(Python run, FMU run) of ``scen`` and ``seed``: summaries and recorded arrays."""
    py, rec_py, out_py, _ = execute(scen.replace(controller__kind=kind), seed)
    path, _ = export_controller(scen, tmp_path / f"{kind}{fmi[0]}.fmu", kind, seed, fmi_version=fmi)
    fm, rec_fm, out_fm, _ = execute(scen.replace(controller__kind="fmu", controller__fmu=str(path)), seed)
    assert out_py.status == out_fm.status == "truncated" and out_py.steps == out_fm.steps == scen.run.n_steps
    assert fm["loop"] == "generic"
    return py, rec_py.arrays(), fm, rec_fm.arrays()


def _max_diff(a, b, key, rows=None):
    return float(np.abs(a[key][:rows] - b[key][:rows]).max())


@pytest.fixture(scope="module")
def paper_fmu(fmu_dir):
    return fmu_dir["four_state_fmi2"]


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["builtin", "paper_fmu"])
def test_never_reached_ball_gives_the_python_run(plant, paper_fmu, tmp_path):
    scen = _scenario(100.0, NEVER, paper_fmu if plant == "paper_fmu" else None)
    py, a, fm, b = _both(scen, tmp_path)
    assert py["theta_norm_max"] < NEVER / 10
    assert _max_diff(a, b, "u") <= 1e-10
    assert _max_diff(a, b, "x") <= 1e-10
    assert _max_diff(a, b, "phi_hat") <= 1e-10
    assert fm["rms_e"] == pytest.approx(py["rms_e"], rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["builtin", "paper_fmu"])
def test_paper_ball_gives_the_python_metrics(plant, paper_fmu, tmp_path):
    scen = _scenario(100.0, 5.0, paper_fmu if plant == "paper_fmu" else None)
    py, a, fm, b = _both(scen, tmp_path)
    assert py["theta_norm_max"] == pytest.approx(5.0, rel=1e-12)       # the projection did act
    assert fm["theta_norm_max"] <= 5.0 * (1 + 1e-12)
    for key in ("rms_e", "rms_f", "rms_e_ss", "rms_f_ss"):
        assert fm[key] == pytest.approx(py[key], rel=1e-3), key
    ten = round(10.0 / scen.run.step)
    contact = int(np.argmax(a["theta_norm"] >= 5.0 * (1 - 1e-9)))      # the Python run's first step on the ball
    assert 0 < contact < ten
    assert _max_diff(a, b, "u", contact) <= 1e-8
    assert _max_diff(a, b, "x", contact) <= 1e-8
    assert _max_diff(a, b, "u", ten) <= 1e-4
    assert _max_diff(a, b, "x", ten) <= 1e-4


@pytest.mark.parametrize("kind", ["lbdnn", "lblstm"])
def test_baselines_export_too(kind, tmp_path):
    py, a, fm, b = _both(_scenario(5.0, NEVER), tmp_path, seed=3, kind=kind)
    assert _max_diff(a, b, "u") <= 1e-10 and _max_diff(a, b, "x") <= 1e-10


def test_fmi3_export_in_our_master(tmp_path):
    py, a, fm, b = _both(_scenario(5.0, 5.0), tmp_path, seed=1, fmi="3.0")
    assert _max_diff(a, b, "u") <= 1e-10 and _max_diff(a, b, "x") <= 1e-10
    assert fm["rms_e"] == pytest.approx(py["rms_e"], rel=1e-12)
