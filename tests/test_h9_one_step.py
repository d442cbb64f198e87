"""The run owns ``h`` (issue 30, point 4): every holder of a copy is checked against it once, a mismatch refused."""

from __future__ import annotations

import pytest

from cosim.config import scenario as sc
from cosim.errors import ConfigError
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.step_size import check_step, step_copies
from cosim.run import runner
from lbkan_fmu.actuation import Actuation
from lbkan_fmu.actuation_kernels import ActuatedController

H = 0.001


def _scenario():
    return sc.Scenario().replace(run__duration=0.02, run__step=H, run__steady_from=0.0)


def _recorder(scen, h=H):
    r = scen.run
    return Recorder(RecordingPlan(r.n_steps, r.record_every, scen.plant.n, h, r.steady_from))


def test_a_run_built_from_its_scenario_holds_one_step():
    scen = _scenario()
    s = runner.setup(scen, 0)
    try:
        rec = _recorder(scen)
        assert step_copies(s.controller, rec) == [("LyapunovController.dt", H), ("Recorder.h", H)]
        check_step(scen.run.step, s.controller, rec)
    finally:
        s.plant.close()


def test_a_controller_with_another_step_is_refused():
    scen = _scenario()
    s = runner.setup(scen, 0)
    try:
        s.controller.dt = 0.002
        with pytest.raises(ConfigError, match=r"^the run's step h = 0\.001 s but LyapunovController\.dt = 0\.002 s: "
                                              r"every holder of the step must be built from \[run\] step$"):
            check_step(H, s.controller, _recorder(scen))
    finally:
        s.plant.close()


def test_a_recorder_with_another_step_is_refused():
    scen = _scenario()
    s = runner.setup(scen, 0)
    try:
        with pytest.raises(ConfigError, match=r"Recorder\.h = 0\.01 s"):
            check_step(H, s.controller, _recorder(scen, h=0.01))
    finally:
        s.plant.close()


def test_the_controller_behind_an_input_map_is_looked_at():
    scen = _scenario()
    s = runner.setup(scen, 0)
    try:
        wrapped = ActuatedController(s.controller, Actuation(4, input_scale=(0.5,) * 4))
        s.controller.dt = 0.0005
        with pytest.raises(ConfigError, match=r"LyapunovController\.dt = 0\.0005 s"):
            check_step(H, wrapped, _recorder(scen))
    finally:
        s.plant.close()


def test_execute_refuses_a_run_whose_controller_holds_another_step(monkeypatch):
    built = []

    def setup(*args, **kw):
        s = runner_setup(*args, **kw)
        s.controller.dt = 2 * H
        built.append(s)
        return s

    runner_setup = runner.setup
    monkeypatch.setattr(runner, "setup", setup)
    with pytest.raises(ConfigError, match=r"LyapunovController\.dt = 0\.002 s"):
        runner.execute(_scenario(), 0)
    assert len(built) == 1 and built[0].plant._closed      # the run's objects were closed
