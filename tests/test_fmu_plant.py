"""FMUPlant (plants/fmu/plant.py): the Plant contract, agreement with the built-in plant, bad input, FMI faults.

Temporary folders are redirected to a per-test folder (``tempfile.tempdir``)
so that every test can check that no extraction folder is left behind.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import signal
import subprocess
import sys
import tempfile
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.loop.master import FAILED, TERMINATED, TRUNCATED, simulate
from cosim.loop.reference import Sinusoid
from lbkan_fmu.controller import LbKANController
from lbkan_fmu.errors import ConfigError, PlantTerminated, RunError
from lbkan_fmu.networks.kan import KAN
from lbkan_fmu.protocol import Sample
from plants import FourStatePlant, Plant, check_plant
from plants.fmu import binding as fmi
from plants.fmu.archive import ArchiveLimits
from plants.fmu.plant import FMUPlant, fmu_info, format_fmu_info

X, U, F = ("x1", "x2", "x3", "x4"), ("u1", "u2", "u3", "u4"), ("f1", "f2", "f3", "f4")
W, U3 = ("w1", "w2", "w3"), ("u1", "u2", "u3")
X0 = np.array([1.0, -2.0, 0.5, 3.0])
H_FAULT, T_FAULT = 0.125, 0.5          # binary-exact: the fault triggers at step k = 4
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def tmp_root(tmp_path, monkeypatch) -> Path:
    """The folder tempfile uses during the test; it must be empty again when the plant is gone."""
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    return root


def four_state(fmu_dir, name="four_state_fmi2", kind="cs", **kw) -> FMUPlant:
    return FMUPlant(fmu_dir[name], U, X, F, kind=kind, **kw)


def rewrite(src: Path, dst: Path, edit=None, drop=lambda name: False, add: dict | None = None) -> Path:
    """Copy an FMU, editing its modelDescription.xml, dropping or adding members."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if drop(info.filename):
                continue
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and edit is not None:
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


class NegX:
    """The trivial controller u = -x (Controller contract of lbkan_fmu/protocol.py)."""

    name, n = "neg", 4

    def reset(self, theta0=None):
        self._u = np.zeros(self.n)

    def step(self, t, x, xd, xd_dot):
        return np.negative(x, out=self._u)

    @property
    def phi_hat(self):
        return np.zeros(self.n)

    @property
    def sample(self):
        return Sample.estimate_only(self.phi_hat)

    def get_params(self):
        return np.zeros(0)

    def set_params(self, theta):
        pass


class Recorder:
    """Observer keeping a copy of every sampled state."""

    def __init__(self, n_steps, n=4):
        self.x = np.full((n_steps, n), np.nan)
        self.status = None

    def observe(self, k, t, x, xd, u, controller):
        self.x[k] = x

    def finish(self, steps, status):
        self.steps, self.status = steps, status


def const_reference(n=4):
    zeros = np.zeros(n)
    return lambda t: (zeros, zeros)


# ---------------------------------------------------------------- contract and agreement

@pytest.mark.parametrize("name, kind, inputs, states, drift", [
    ("four_state_fmi2", "cs", U, X, F), ("four_state_fmi2", "me", U, X, F),
    ("four_state_fmi3", "cs", U, X, F), ("four_state_fmi3", "me", U, X, None),
    ("rigid_body_fmi2", "cs", U3, W, ("f1", "f2", "f3")), ("rigid_body_fmi3", "me", U3, W, None),
    ("faulty_fmi2", "auto", U, X, F),
])
def test_meets_the_plant_contract(fmu_dir, tmp_root, name, kind, inputs, states, drift):
    plant = FMUPlant(fmu_dir[name], inputs, states, drift, kind=kind)
    assert isinstance(plant, Plant)
    assert (plant.input_names, plant.output_names) == (inputs, states)
    check_plant(plant)
    assert list(tmp_root.iterdir()) == []


@pytest.mark.parametrize("name, kind, integrator, n_sub", [
    ("four_state_fmi2", "cs", "rk4", 1), ("four_state_fmi3", "cs", "rk4", 1),
    ("four_state_fmi2", "me", "rk4", 1), ("four_state_fmi3", "me", "rk4", 1),
    ("four_state_fmi2", "cs", "euler", 1), ("four_state_fmi3", "me", "euler", 1),
    ("four_state_fmi2", "me", "rk4", 3), ("four_state_fmi3", "cs", "rk4", 3),
])
def test_open_loop_matches_builtin_plant(fmu_dir, name, kind, integrator, n_sub):
    h, n_steps = 1e-3, 10_000
    opts = ({"start_values": {"integrator": int(integrator == "rk4"), "n_substeps": n_sub}} if kind == "cs"
            else {"integrator": integrator, "n_substeps": n_sub})
    ref = FourStatePlant(integrator=integrator, n_substeps=n_sub)
    us = np.random.default_rng(7).uniform(-3, 3, size=(n_steps, 4))
    with four_state(fmu_dir, name, kind, **opts) as plant:
        worst = np.max(np.abs(plant.reset(X0) - ref.reset(X0)))
        for k in range(n_steps):
            y, r = plant.step(k * h, h, us[k]), ref.step(k * h, h, us[k])
            worst = max(worst, np.max(np.abs(y - r)))
        assert worst <= 1e-12
        np.testing.assert_allclose(plant.drift(y), ref.drift(r), rtol=0, atol=1e-12)
        assert np.max(np.abs(y - X0)) > 0.1     # it really moved


def closed_loop(plant, n_steps=10_000, h=1e-3):
    kan = KAN((4, 6, 4, 4))
    ctrl = LbKANController(kan, h, kan.init_params(np.random.default_rng(0)))
    ref = Sinusoid(np.full(4, 1.0), np.full(4, 0.3), np.full(4, 0.5))
    x0 = np.random.default_rng(0).uniform(-8, 8, size=4)
    rec = Recorder(n_steps)
    out = simulate(plant, ctrl, ref, 0.0, h, n_steps, observers=[rec], x0=x0)
    assert out.status == TRUNCATED and out.steps == n_steps and rec.status == TRUNCATED
    return rec.x


@pytest.fixture(scope="module")
def builtin_closed_loop():
    return closed_loop(FourStatePlant(integrator="rk4"))


@pytest.mark.parametrize("name, kind", [("four_state_fmi2", "cs"), ("four_state_fmi3", "cs"),
                                        ("four_state_fmi2", "me"), ("four_state_fmi3", "me")])
def test_closed_loop_lbkan_matches_builtin_plant(fmu_dir, builtin_closed_loop, name, kind):
    """The 10 s paper-like run (h = 1e-3, x0 ~ U(-8, 8) seed 0) with the FMU instead of the built-in plant."""
    with four_state(fmu_dir, name, kind) as plant:
        x = closed_loop(plant)
    assert np.max(np.abs(x - builtin_closed_loop)) <= 1e-9


def test_reset_is_repeatable_and_takes_t0(fmu_dir):
    with four_state(fmu_dir, t0=2.0) as plant:
        runs = []
        for _ in range(3):
            np.testing.assert_array_equal(plant.reset(X0), X0)
            runs.append([plant.step(2.0 + k * 0.01, 0.01, np.ones(4)).copy() for k in range(20)])
        assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[1], runs[2])
        ref = FourStatePlant(X0)
        ref.reset()
        for k in range(20):
            r = ref.step(2.0 + k * 0.01, 0.01, np.ones(4))
        np.testing.assert_array_equal(runs[0][-1], r)
        assert plant.reset(t0=0.0).tolist() == [0.0] * 4     # FMU start values when x0 is not given


def test_start_values_and_no_drift(fmu_dir):
    with FMUPlant(fmu_dir["rigid_body_fmi2"], U3, W, start_values={"c": 0.0, "d_amp": 0.0}) as plant:
        assert plant.drift(None) is None
        plant.reset([0.3, 1.0, -0.5])
        for k in range(10):
            plant.step(k * 1e-3, 1e-3, np.zeros(3))
        assert plant.fmi_version == "2.0" and plant.kind == "cs" and plant.model_identifier == "rigid_body_fmi2"


def test_misuse_raises_runtime_error(fmu_dir):
    plant = four_state(fmu_dir)
    with pytest.raises(RuntimeError, match="before reset"):
        plant.step(0.0, 1e-3, np.zeros(4))
    with pytest.raises(RuntimeError, match="drift"):
        plant.drift(None)
    plant.close()
    with pytest.raises(RuntimeError, match="after close"):
        plant.reset()


@pytest.mark.parametrize("name, kind", [("four_state_fmi2", "cs"), ("four_state_fmi3", "me")])
def test_fmu_state_round_trip(fmu_dir, name, kind):
    with four_state(fmu_dir, name, kind) as plant:
        assert plant.can_get_set_state
        plant.reset(X0)
        for k in range(50):
            plant.step(k * 1e-3, 1e-3, np.ones(4))
        snap = plant.get_state()
        first = [plant.step(k * 1e-3, 1e-3, np.ones(4)).copy() for k in range(50, 80)]
        plant.set_state(snap)
        again = [plant.step(k * 1e-3, 1e-3, np.ones(4)).copy() for k in range(50, 80)]
        plant.free_state(snap)
        assert np.array_equal(first, again)


def test_fmu_state_needs_the_capability(fmu_dir, tmp_path):
    path = rewrite(fmu_dir["four_state_fmi2"], tmp_path / "nostate.fmu",
                   edit=lambda xml: xml.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"'))
    with FMUPlant(path, U, X) as plant:
        assert not plant.can_get_set_state
        plant.reset()
        with pytest.raises(ConfigError, match="does not support get/set FMU state.*canGetAndSetFMUstate"):
            plant.get_state()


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
    bad(lambda: FMUPlant(me_only, U, X, kind="cs"), tmp_root, "me_only.fmu", "offers only model exchange",
        "co-simulation (kind='cs') was asked for")
    cs_only = rewrite(fmu_dir[name], tmp_path / "cs_only.fmu",
                      edit=lambda xml: re.sub(r"<ModelExchange\b[^>]*?(/>|>.*?</ModelExchange>)", "", xml, flags=re.S))
    bad(lambda: FMUPlant(cs_only, U, X, kind="me"), tmp_root, "cs_only.fmu", "offers only co-simulation",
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
    bad(lambda: FMUPlant(path, U, X, start_values={"fault_mod": 1}), tmp_root, "'fault_mod'", "'fault_mode'")
    bad(lambda: FMUPlant(path, U, X, ("f1", "f2", "f3", "zzz")), tmp_root, "'zzz'", "drift")


def test_wrong_variables(fmu_dir, tmp_root):
    path = fmu_dir["four_state_fmi2"]
    bad(lambda: FMUPlant(path, X, X), tmp_root, "input 'x1' has causality 'output'")
    FMUPlant(path, U, X[:3]).close()     # a plant may have more inputs than measured states (observe-only)
    bad(lambda: FMUPlant(path, U, ("x1", "x1", "x2", "x3")), tmp_root, "names 'x1' twice")
    # model exchange reads a state that is no continuous state from the FMU; x(0) cannot go there
    with FMUPlant(path, U, F, kind="me") as plant, pytest.raises(ConfigError, match="'f1' cannot receive x0"):
        plant.reset(X0)
    bad(lambda: FMUPlant(path, U, ("x1", "x2", "x3", "integrator")), tmp_root, "'integrator' is Integer")
    bad(lambda: FMUPlant(path, U, X, start_values={"integrator": 0.5}), tmp_root, "'integrator'", "int")
    bad(lambda: FMUPlant(path, U, X, start_values={"f1": 1.0}), tmp_root, "'f1' cannot be given a start value")
    bad(lambda: FMUPlant(path, U, X, kind="xyz"), tmp_root, "kind must be one of")
    bad(lambda: FMUPlant(path, U, X, integrator="heun"), tmp_root, "integrator must be")
    bad(lambda: FMUPlant(path, U, X, n_substeps=0), tmp_root, "n_substeps")
    bad(lambda: FMUPlant(path, U, X, log_file=Path("/no/such/dir/log.txt")), tmp_root, "cannot open log file")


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


def test_unsafe_or_oversized_archive(fmu_dir, tmp_path, tmp_root):
    src = fmu_dir["four_state_fmi2"]
    evil = rewrite(src, tmp_path / "evil.fmu", add={"../../evil.txt": b"owned"})
    bad(lambda: FMUPlant(evil, U, X), tmp_root, "evil.fmu", "'../../evil.txt'", "'..' component")
    assert not (tmp_path / "evil.txt").exists()
    bad(lambda: FMUPlant(src, U, X, limits=ArchiveLimits(max_members=3)), tmp_root, "members", "limit of 3")
    bad(lambda: FMUPlant(src, U, X, limits=ArchiveLimits(max_total_bytes=1000)), tmp_root, "bytes",
        "limit of 1000")


# ---------------------------------------------------------------- FMI statuses (faulty_fmi2)

@pytest.fixture
def calls(monkeypatch) -> list[str]:
    """Record the binding's life-cycle calls (terminate, free, reset, abandon)."""
    seen: list[str] = []
    for op in ("terminate", "free", "reset", "abandon", "set_fmu_state"):
        original = getattr(fmi._Binding, op)

        def spy(self, *a, _op=op, _f=original):
            seen.append(_op)
            return _f(self, *a)
        monkeypatch.setattr(fmi._Binding, op, spy)
    return seen


def faulty(fmu_dir, mode, **kw) -> FMUPlant:
    plant = FMUPlant(fmu_dir["faulty_fmi2"], U, X, F, start_values={"fault_mode": mode, "fault_time": T_FAULT}, **kw)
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
    from plants.fmu.plant import FMUPlant
    plant = FMUPlant(sys.argv[1], ["u1", "u2", "u3", "u4"], ["x1", "x2", "x3", "x4"],
                     start_values={"fault_mode": 5, "fault_time": 0.5})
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


# ---------------------------------------------------------------- resources and info

def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs /proc")
def test_create_run_close_cycles_do_not_leak(fmu_dir, tmp_root):
    u = np.zeros(4)
    for i in range(200):
        plant = FMUPlant(fmu_dir["four_state_fmi2"], U, X, F)
        plant.reset(X0)
        for k in range(100):
            plant.step(k * 1e-3, 1e-3, u)
        plant.close()
        if i + 1 == 50:
            after_50 = rss_bytes()
    growth = (rss_bytes() - after_50) / after_50
    assert growth < 0.05, f"resident memory grew {growth:.1%} from cycle 50 to 200"
    assert list(tmp_root.iterdir()) == []


def test_fmu_info(fmu_dir):
    info = fmu_info(fmu_dir["four_state_fmi3"])
    assert info["fmi_version"] == "3.0" and info["co_simulation"] and info["model_exchange"]
    assert info["model_identifiers"] == {"CoSimulation": "four_state_fmi3", "ModelExchange": "four_state_fmi3"}
    assert info["binary_for_this_platform"] and info["platforms"] == [info["this_platform"]]
    assert info["capabilities"]["CoSimulation"]["canGetAndSetFMUState"] is True
    assert info["continuous_states"] == list(X)
    by_name = {v["name"]: v for v in info["variables"]}
    assert by_name["u1"]["causality"] == "input" and by_name["d_freq"]["unit"] == "rad/s"
    faulty_info = fmu_info(fmu_dir["faulty_fmi2"])
    assert faulty_info["co_simulation"] and not faulty_info["model_exchange"]
    assert faulty_info["capabilities"]["CoSimulation"]["canHandleVariableCommunicationStepSize"] is True
    text = format_fmu_info(info)
    assert "FMI 3.0" in text and "canGetAndSetFMUState" in text
    assert re.search(r"^fault_mode\s+53\s+Integer\s+parameter\s+fixed\s+0", format_fmu_info(faulty_info), re.M)


def test_fmu_info_bad_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        fmu_info(tmp_path / "missing.fmu")
