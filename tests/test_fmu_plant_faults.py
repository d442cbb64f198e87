"""FMUPlant: bad input (one-line errors), FMI statuses (Discard, Error, Fatal, crashes, warnings), model-exchange events."""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.loop.master import FAILED, TERMINATED, simulate
from lbkan_fmu.errors import ConfigError, PlantTerminated, RunError
from plants import FourStatePlant, check_plant
from plants.fmu import binding as fmi
from plants.fmu.archive import ArchiveLimits
from plants.fmu.plant import FMUPlant, FMUPlantOptions

from tests.fmu_plant_helpers import X, U, F, X0, H_FAULT, T_FAULT, REPO, four_state, rewrite, NegX, Recorder, const_reference


# ---------------------------------------------------------------- bad input (SPEC §8)

def bad(make, tmp_root: Path, *needles: str) -> str:
    with pytest.raises(ConfigError) as e:
        plant = make()
        plant.reset(X0)
        plant.close()
    msg = str(e.value)
    assert "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert list(tmp_root.iterdir()) == [], "a failed construction left a temporary folder"
    return msg


def test_missing_file_and_not_a_zip(fmu_dir, tmp_path, tmp_root):
    bad(lambda: FMUPlant(tmp_path / "nope.fmu", U, X), tmp_root, "nope.fmu", "does not exist")
    (tmp_path / "text.fmu").write_text("hello")
    bad(lambda: FMUPlant(tmp_path / "text.fmu", U, X), tmp_root, "text.fmu", "not a zip")


def test_malformed_model_description(fmu_dir, tmp_path, tmp_root):
    broken = rewrite(fmu_dir["four_state_fmi2"], tmp_path / "broken.fmu", edit=lambda xml: xml[: len(xml) // 2])
    bad(lambda: FMUPlant(broken, U, X), tmp_root, "broken.fmu", "malformed modelDescription.xml")
    invalid = rewrite(fmu_dir["four_state_fmi3"], tmp_path / "invalid.fmu",
                      edit=lambda xml: xml.replace("<ModelVariables>", "<ModelVariables><Bogus/>"))
    bad(lambda: FMUPlant(invalid, U, X), tmp_root, "invalid.fmu", "malformed modelDescription.xml")
    none = rewrite(fmu_dir["four_state_fmi2"], tmp_path / "none.fmu", drop=lambda n: n == "modelDescription.xml")
    bad(lambda: FMUPlant(none, U, X), tmp_root, "none.fmu", "no modelDescription.xml")


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_interface_not_offered(fmu_dir, tmp_path, tmp_root, name):
    me_only = rewrite(fmu_dir[name], tmp_path / "me_only.fmu",
                      edit=lambda xml: re.sub(r"<CoSimulation\b[^>]*?(/>|>.*?</CoSimulation>)", "", xml, flags=re.S))
    bad(lambda: FMUPlant(me_only, U, X, options=FMUPlantOptions(kind="cs")), tmp_root, "me_only.fmu",
        "offers only model exchange",
        "co-simulation (kind='cs') was asked for")
    cs_only = rewrite(fmu_dir[name], tmp_path / "cs_only.fmu",
                      edit=lambda xml: re.sub(r"<ModelExchange\b[^>]*?(/>|>.*?</ModelExchange>)", "", xml, flags=re.S))
    bad(lambda: FMUPlant(cs_only, U, X, options=FMUPlantOptions(kind="me")), tmp_root, "cs_only.fmu",
        "offers only co-simulation",
        "model exchange (kind='me') was asked for")
    with FMUPlant(me_only, U, X) as auto:    # auto takes what is offered
        assert auto.kind == "me"
        check_plant(auto)


def test_unknown_variables_suggest_close_matches(fmu_dir, tmp_root):
    path = fmu_dir["faulty_fmi2"]
    msg = bad(lambda: FMUPlant(path, U, ("x1", "x2", "x3", "xx4")), tmp_root, "faulty_fmi2.fmu", "'xx4'",
              "did you mean", "'x4'")
    assert "given as a state" in msg
    bad(lambda: FMUPlant(path, ("u1", "u2", "u3", "U4"), X), tmp_root, "'U4'", "'u4'")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(start_values={"fault_mod": 1})), tmp_root,
        "'fault_mod'", "'fault_mode'")
    bad(lambda: FMUPlant(path, U, X, ("f1", "f2", "f3", "zzz")), tmp_root, "'zzz'", "drift")


def test_wrong_variables(fmu_dir, tmp_root):
    path = fmu_dir["four_state_fmi2"]
    bad(lambda: FMUPlant(path, X, X), tmp_root, "input 'x1' has causality 'output'")
    FMUPlant(path, U, X[:3]).close()     # a plant may have more inputs than measured states (observe-only)
    bad(lambda: FMUPlant(path, U, ("x1", "x1", "x2", "x3")), tmp_root, "names 'x1' twice")
    # model exchange reads a state that is no continuous state from the FMU; x(0) cannot go there
    with FMUPlant(path, U, F, options=FMUPlantOptions(kind="me")) as plant, \
            pytest.raises(ConfigError, match="'f1' cannot receive x0"):
        plant.reset(X0)
    bad(lambda: FMUPlant(path, U, ("x1", "x2", "x3", "integrator")), tmp_root, "'integrator' is Integer")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(start_values={"integrator": 0.5})), tmp_root,
        "'integrator'", "int")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(start_values={"f1": 1.0})), tmp_root,
        "'f1' cannot be given a start value")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(kind="xyz")), tmp_root, "kind must be one of")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(integrator="heun")), tmp_root, "integrator must be")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(n_substeps=0)), tmp_root, "n_substeps")
    bad(lambda: FMUPlant(path, U, X, options=FMUPlantOptions(log_file=Path("/no/such/dir/log.txt"))), tmp_root,
        "cannot open log file")


def test_bad_x0(fmu_dir, tmp_root):
    with four_state(fmu_dir) as plant:
        for x0 in ([1.0, 2.0], [np.nan, 0, 0, 0]):
            with pytest.raises(ConfigError, match="x0 must be 4 finite numbers"):
                plant.reset(x0)


def test_no_binary_for_this_platform(fmu_dir, tmp_path, tmp_root):
    src = fmu_dir["four_state_fmi2"]
    none = rewrite(src, tmp_path / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    bad(lambda: FMUPlant(none, U, X), tmp_root, "nobin.fmu", "no binary for this platform",
        "binaries for: none", "C sources")
    other = rewrite(src, tmp_path / "winonly.fmu", drop=lambda n: n.startswith("binaries/"),
                    add={"binaries/win64/four_state_fmi2.dll": b"MZ"})
    bad(lambda: FMUPlant(other, U, X), tmp_root, "winonly.fmu", "binaries for: win64")


def test_a_binary_that_does_not_load(fmu_dir, tmp_path, tmp_root):
    # Not a shared library: the one-line error, and the process still in its own working directory
    # (fmpy leaves it in the binaries folder, deleted with the extraction, when loading fails).
    src = fmu_dir["four_state_fmi2"]
    member = next(n for n in zipfile.ZipFile(src).namelist() if n.endswith(".so"))
    broken = rewrite(src, tmp_path / "broken.fmu", drop=lambda n: n == member, add={member: b"not a library"})
    cwd = os.getcwd()
    bad(lambda: FMUPlant(broken, U, X), tmp_root, "broken.fmu", "cannot load its binary")
    assert os.getcwd() == cwd


def test_unsafe_or_oversized_archive(fmu_dir, tmp_path, tmp_root):
    src = fmu_dir["four_state_fmi2"]
    evil = rewrite(src, tmp_path / "evil.fmu", add={"../../evil.txt": b"owned"})
    bad(lambda: FMUPlant(evil, U, X), tmp_root, "evil.fmu", "'../../evil.txt'", "'..' component")
    assert not (tmp_path / "evil.txt").exists()
    bad(lambda: FMUPlant(src, U, X, options=FMUPlantOptions(limits=ArchiveLimits(max_members=3))), tmp_root,
        "members", "limit of 3")
    bad(lambda: FMUPlant(src, U, X, options=FMUPlantOptions(limits=ArchiveLimits(max_total_bytes=1000))), tmp_root,
        "bytes",
        "limit of 1000")


# ---------------------------------------------------------------- FMI statuses (faulty_fmi2)

@pytest.fixture
def calls(monkeypatch) -> list[str]:
    """Record the binding's life-cycle calls (terminate, free, reset, abandon)."""
    seen: list[str] = []
    for op in ("terminate", "free", "reset", "abandon", "set_fmu_state"):
        original = getattr(fmi.Binding, op)

        def spy(self, *a, _op=op, _f=original):
            seen.append(_op)
            return _f(self, *a)
        monkeypatch.setattr(fmi.Binding, op, spy)
    return seen


def faulty(fmu_dir, mode, **kw) -> FMUPlant:
    options = FMUPlantOptions(start_values={"fault_mode": mode, "fault_time": T_FAULT}, **kw)
    plant = FMUPlant(fmu_dir["faulty_fmi2"], U, X, F, options=options)
    plant.reset(X0)
    for k in range(4):
        plant.step(k * H_FAULT, H_FAULT, np.zeros(4))
    return plant


def test_discard_terminates_the_run(fmu_dir, tmp_root, calls):
    plant = faulty(fmu_dir, 1)
    with pytest.raises(PlantTerminated) as e:
        plant.step(4 * H_FAULT, H_FAULT, np.zeros(4))
    assert e.value.t == T_FAULT and "fmi2DoStep returned Discard" in e.value.reason
    assert calls == ["terminate", "free"] and list(tmp_root.iterdir()) == []
    with pytest.raises(RuntimeError, match="after the run ended"):
        plant.step(5 * H_FAULT, H_FAULT, np.zeros(4))
    # The master ends the run cleanly, recording the time reached; the plant can run again.
    rec = Recorder(100)
    out = simulate(plant, NegX(), const_reference(), 0.0, H_FAULT, 100, observers=[rec], x0=X0)
    assert (out.status, out.t_end, out.steps) == (TERMINATED, T_FAULT, 4) and rec.status == TERMINATED
    plant.close()
    plant.close()
    assert list(tmp_root.iterdir()) == []


def test_error_frees_without_terminate(fmu_dir, tmp_path, tmp_root, calls):
    log_file = tmp_path / "fmu.log"
    plant = faulty(fmu_dir, 2, log_file=log_file)
    with pytest.raises(RunError) as e:
        plant.step(4 * H_FAULT, H_FAULT, np.zeros(4))
    msg = str(e.value)
    assert str(fmu_dir["faulty_fmi2"]) in msg and "fmi2DoStep returned Error at t=0.5" in msg
    assert "injected error" in msg and "\n" not in msg
    assert calls == ["free"], calls          # freeInstance, never terminate, after Error
    assert list(tmp_root.iterdir()) == []
    plant.close()
    assert calls == ["free"]
    assert "fault_mode 2: injected error in doStep" in log_file.read_text()


def test_fatal_makes_no_further_call(fmu_dir, tmp_root, calls):
    plant = faulty(fmu_dir, 3)
    with pytest.raises(RunError, match=r"fmi2DoStep returned Fatal at t=0\.5"):
        plant.step(4 * H_FAULT, H_FAULT, np.zeros(4))
    assert calls == ["abandon"] and list(tmp_root.iterdir()) == []
    with pytest.raises(RuntimeError):
        plant.step(5 * H_FAULT, H_FAULT, np.zeros(4))
    plant.close()
    assert calls == ["abandon"]


def test_nan_outputs_are_returned(fmu_dir, tmp_root):
    plant = faulty(fmu_dir, 4)
    y = plant.step(4 * H_FAULT, H_FAULT, np.zeros(4))
    assert np.all(np.isnan(y)) and np.all(np.isnan(plant.drift(y)))
    out = simulate(plant, NegX(), const_reference(), 0.0, H_FAULT, 100, x0=X0)
    assert out.status == FAILED and out.steps == 5 and "non-finite state" in out.message
    plant.close()
    assert list(tmp_root.iterdir()) == []


ABORT_CHILD = textwrap.dedent("""
    import resource, sys
    import numpy as np
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))    # no core file
    from plants.fmu.plant import FMUPlant, FMUPlantOptions
    plant = FMUPlant(sys.argv[1], ["u1", "u2", "u3", "u4"], ["x1", "x2", "x3", "x4"],
                     options=FMUPlantOptions(start_values={"fault_mode": 5, "fault_time": 0.5}))
    plant.reset()
    for k in range(4):
        plant.step(k * 0.125, 0.125, np.zeros(4))
    print("before fault ok", flush=True)
    plant.step(0.5, 0.125, np.zeros(4))
    print("survived", flush=True)
""")


def test_abort_kills_only_the_child(fmu_dir, tmp_path):
    parent = four_state(fmu_dir)
    parent.reset(X0)
    env = {**os.environ, "PYTHONFAULTHANDLER": "", "TMPDIR": str(tmp_path),
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", ABORT_CHILD, str(fmu_dir["faulty_fmi2"])], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path, env=env)
    assert "before fault ok" in proc.stdout, proc.stderr
    assert "survived" not in proc.stdout
    assert proc.returncode == -signal.SIGABRT, (proc.returncode, proc.stderr)
    y = parent.step(0.0, 1e-3, np.zeros(4))             # the parent is unharmed
    assert np.all(np.isfinite(y))
    parent.close()


def test_warning_is_logged_and_the_run_goes_on(fmu_dir, monkeypatch, caplog):
    original = fmi.Fmi2Binding.do_step

    def warn_at_second_step(self):
        step, n = original(self), [0]

        def do_step(t, h):
            n[0] += 1
            return step(t, h) or (fmi.WARNING if n[0] == 2 else fmi.OK)
        return do_step
    monkeypatch.setattr(fmi.Fmi2Binding, "do_step", warn_at_second_step)
    with caplog.at_level(logging.WARNING, logger="plants.fmu.plant"), four_state(fmu_dir) as plant:
        plant.reset(X0)
        for k in range(4):
            plant.step(k * 0.01, 0.01, np.zeros(4))
    assert [r.getMessage() for r in caplog.records if "Warning" in r.getMessage()] == [
        f"FMU {fmu_dir['four_state_fmi2']}: fmi2DoStep returned Warning at t=0.01"]


# ---------------------------------------------------------------- model-exchange events

def test_me_events(fmu_dir, monkeypatch, caplog):
    """Event logic on an FMU without events: a faked enterEventMode request, a time event inside a step
    (stepped to), and an event indicator ``z = x1 - 1.03`` whose sign change is located."""
    original = fmi.Fmi2Binding.me_ops
    log: list[str] = []
    level = 1.03

    def me_ops(self):
        ops = original(self)
        state = {"completed": 0}
        xs = (fmi.c_double * 4)()

        def completed():
            s, enter, term = ops.completed_integrator_step()
            state["completed"] += 1
            return s, enter or state["completed"] == 3, term

        def new_discrete_states():
            s, again, term, changed, defined, nxt = ops.new_discrete_states()
            log.append("nds")
            # a time event inside step 10, until it has been handled
            return s, again, term, changed, len(log) < 4, 0.01055

        def indicators(buf, nz):
            ops.get_states(xs, 4)
            buf[0] = xs[0] - level
            return fmi.OK
        return ops._replace(completed_integrator_step=completed, new_discrete_states=new_discrete_states,
                            get_event_indicators=indicators)
    monkeypatch.setattr(fmi.Fmi2Binding, "me_ops", me_ops)
    ref = FourStatePlant()
    u = np.ones(4)
    with caplog.at_level(logging.WARNING, logger="plants.fmu.plant"), \
            four_state(fmu_dir, kind="me", event_tolerance=1e-12) as plant:
        plant._spec = dataclasses.replace(plant._spec, n_event_indicators=1)
        plant.reset(X0)
        ref.reset(X0)
        xs = [X0.copy()]
        for k in range(15):
            xs.append(plant.step(k * 1e-3, 1e-3, u).copy())
        events = plant.event_times
    assert not caplog.records        # nothing is left unlocated or deferred any more
    # initialisation, the enterEventMode request (step 3), the time event (step 11), the state event
    assert len(log) == 4 and len(events) == 1
    (t_ev,) = events
    k = int(t_ev / 1e-3)
    assert 0 < k < 15 and k != 10
    # independent check: one RK4 step of the built-in plant from that step's start to t_ev reaches the
    # level, two tolerances earlier it does not

    def x1_at(t):
        ref.reset(xs[k])
        return ref.step(k * 1e-3, t - k * 1e-3, u)[0]
    assert x1_at(t_ev) >= level > x1_at(t_ev - 2e-12)
