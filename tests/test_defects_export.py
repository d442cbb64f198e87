"""Issue 29, items 12-16: the exported controller FMU (value references, size limit, validation,
non-finite inputs, the output path, interrupts, a full input map through ``[controller] kind = "fmu"``).

The tests of the generated ``modelDescription.xml`` do not compile; the others
export real FMUs with the system C compiler.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter

import numpy as np
import pytest

from fmus.export import ExportSpec, generate
from lbkan_fmu.controller import LawGains
from lbkan_fmu.networks.kan import KAN
from tests.child_signals import sigint_default

#: 16 edges of 6403 coefficients: 102 448 parameters, past the old blocks of 100 000 references.
BIG = KAN((4, 4), grid_size=6400)


def _references(xml: str) -> list[tuple[str, int]]:
    root = ET.fromstring(xml)
    return [(v.get("name"), int(v.get("valueReference"))) for v in root.find("ModelVariables")]


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_value_references_do_not_overlap_above_99999_parameters(fmi):
    """Item 12: θ̂ of more than 99 999 parameters used to share references with theta / v (FMI 2.0)."""
    assert BIG.num_params > 100_000
    spec = ExportSpec(BIG, np.zeros(BIG.num_params), LawGains(), 1e-3, fmi)
    refs = _references(generate.model_description(spec))
    counts = Counter(vr for _, vr in refs)
    assert [vr for vr, c in counts.items() if c > 1] == []
    by_name = dict(refs)
    if fmi == "2.0":
        theta0 = [by_name[f"theta0[{i}]"] for i in range(1, BIG.num_params + 1)]
        theta = [by_name[f"theta[{i}]"] for i in range(1, BIG.num_params + 1)]
        # each array's scalars are consecutive, and the groups after θ̂ start past its end
        assert np.all(np.diff(theta0) == 1) and np.all(np.diff(theta) == 1)
        assert theta[0] > theta0[-1] and by_name["v[1]"] > theta[-1]
        assert min(vr for name, vr in refs if name.startswith("state_offset")) > theta[-1]
    # the table the C side decodes with is the one the description was written from
    header = generate.model_config_header(spec)
    line = next(ln for ln in header.splitlines() if ln.startswith("#define VR_STARTS "))
    starts = [int(s) for s in line.split(" ", 2)[2].split(", ")]
    assert starts == list(spec.vr_starts()) and starts == sorted(set(starts))


def test_small_exports_keep_their_value_references():
    """Below 100 000 parameters the references are those of every earlier export (VR_BASE * group + i)."""
    net = KAN((4, 6, 4, 4))
    by_name = dict(_references(generate.model_description(ExportSpec(net, np.zeros(net.num_params), LawGains(),
                                                                       1e-3, "2.0"))))
    assert (by_name["x[1]"], by_name["u[4]"], by_name["k_e"], by_name["theta0[1]"], by_name["theta[1]"],
            by_name["state_offset[4]"]) == (100001, 400004, 700000, 1600001, 1700001, 2300004)


# ---------------------------------------------------------------- the export checks (compiler stubbed)

import contextlib  # noqa: E402
import io  # noqa: E402
from pathlib import Path  # noqa: E402

from cosim.cli import main  # noqa: E402
from fmus.export import package_fmu as build  # noqa: E402


def _stub_compiler(monkeypatch) -> list:
    """Replace the compile by writing a placeholder library; returns the list of compiles asked for."""
    calls = []

    def fake(spec, src, library, compiler):
        calls.append(library)
        library.parent.mkdir(parents=True, exist_ok=True)
        library.write_bytes(b"not a library: the compiler is stubbed in this test")

    monkeypatch.setattr(build, "compile_sources", fake)
    return calls


def _cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_an_invalid_export_is_refused_and_not_written(monkeypatch, tmp_path):
    """Item 12: every export goes through fmpy.validation.validate_fmu; an invalid one leaves ``--out`` alone."""
    _stub_compiler(monkeypatch)
    real = generate.model_description
    # u as a continuous parameter: a combination of causality and variability FMI forbids
    monkeypatch.setattr(generate, "model_description", lambda spec: real(spec).replace(
        'name="u[1]" valueReference="400001" description="the input to apply: the law\'s v through the input '
        'map, clipped to [u_min, u_max]" causality="output"',
        'name="u[1]" valueReference="400001" description="broken on purpose" causality="parameter"', 1))
    out = tmp_path / "K.fmu"
    out.write_bytes(b"an earlier export")
    code, _, err = _cli("fmu", "export", "--out", str(out))
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "the exported FMU is not valid" in err and "validate_fmu" in err and f"{out} was not written" in err
    assert out.read_bytes() == b"an earlier export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["K.fmu"]


def test_a_valid_export_passes_validation_and_replaces_the_file(monkeypatch, tmp_path):
    calls = _stub_compiler(monkeypatch)
    out = tmp_path / "K.fmu"
    out.write_bytes(b"an earlier export")
    code, stdout, err = _cli("fmu", "export", "--out", str(out), "--fmi", "3")
    assert code == 0, err
    assert len(calls) == 1 and "-> " + str(out) in stdout
    assert build.problems_of(out) == []


@pytest.mark.parametrize("fmi, broken", [
    ("2.0", None), ("3.0", None),
    ("2.0", ("causality=\"output\"", "causality=\"parameter\"")),
    ("3.0", ("causality=\"output\"", "causality=\"parameter\"")),
    ("2.0", ("name=\"theta[2]\"", "name=\"theta[2\"")),      # a name the grammar refuses
    ("2.0", ("name=\"theta[2]\"", "name=\"theta[1]\"")),     # a name twice
    ("3.0", ("name=\"x\"", "name=\"2x\"")),
])
def test_the_checks_find_what_validate_fmu_finds(tmp_path, fmi, broken):
    """problems_of (names once per pattern) reports what fmpy.validation.validate_fmu reports, at any size."""
    from fmpy.validation import validate_fmu

    net = KAN((2, 2), grid_size=1, spline_order=1)
    spec = ExportSpec(net, np.zeros(net.num_params), LawGains(), 1e-3, fmi)
    root = tmp_path / "fmu"
    build.stage(spec, root)
    md = root / "modelDescription.xml"
    if broken:
        text = md.read_text()
        assert broken[0] in text
        md.write_text(text.replace(broken[0], broken[1], 1))
    fmu = tmp_path / "K.fmu"
    build.zip_into(root, fmu)
    expected = validate_fmu(str(fmu))
    assert bool(expected) == bool(broken)
    assert build.problems_of(fmu) == expected


@pytest.mark.parametrize("fmi, limit, hidden", [("2", 150_000, 4), ("3", 1_000_000, 30)])
def test_an_export_larger_than_the_limit_is_refused_before_compiling(monkeypatch, tmp_path, fmi, limit, hidden):
    """Item 12: the size an export may have is stated, and a larger one refused at once (one line, exit 2)."""
    calls = _stub_compiler(monkeypatch)
    assert build.MAX_PARAMS[f"{fmi}.0"] == limit
    scenario = tmp_path / "big.toml"
    # 8 * hidden edges of grid_size + 4 coefficients each: just above the limit
    edges = 8 * hidden
    grid = limit // edges - 3
    scenario.write_text(f"[controller.lbkan]\nwidths = [4, {hidden}, 4]\ngrid_size = {grid}\n"
                        "grid_ranges = [[-8.0, 8.0], [-2.0, 2.0]]\n")
    code, _, err = _cli("fmu", "export", str(scenario), "--fmi", fmi, "--out", str(tmp_path / "K.fmu"))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{edges * (grid + 4):,} parameters; an FMI {fmi}.0 export takes at most {limit:,}" in err
    if fmi == "2":
        assert "--fmi 3" in err
    assert calls == [] and not (tmp_path / "K.fmu").exists()


# ---------------------------------------------------------------- item 13: non-finite inputs (compiled)

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402

from cosim.config import scenario as sc  # noqa: E402
from cosim.run.export_controller import export_controller  # noqa: E402

H = 1e-3
FULL_B = [[1.0, 0.2, 0.0, 0.0], [0.0, 1.0, 0.1, 0.0], [0.0, 0.0, 1.0, 0.0], [0.1, 0.0, 0.0, 1.0]]
#: limits that bind now and then, the freeze rule (the default adapt_saturated); FMI 2.0 with a full B (item 16)
EXPORTS = {"2.0": dict(plant__u_min=[-6.0], plant__u_max=[6.0], plant__input_matrix=FULL_B),
           "3.0": dict(plant__u_min=[-6.0], plant__u_max=[6.0], plant__input_scale=[1.2, 0.8, 1.0, 1.5])}


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    root = tmp_path_factory.mktemp("nonfinite")
    out = {}
    for fmi, plant in EXPORTS.items():
        scen = sc.Scenario().replace(**plant)
        out[fmi] = export_controller(scen, root / f"K{fmi[0]}.fmu", fmi_version=fmi)[0]
    return out


class Driver:
    """An fmpy slave of the exported controller with logging on; messages collected in ``log``."""

    def __init__(self, path, name, capfd):
        self.capfd = capfd
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log = []
        cls = FMU3Slave if self.v3 else FMU2Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=extract(str(path)),
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.v3:
            self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
            self.fmu.enterInitializationMode(startTime=0.0)
        else:   # fmpy's default logger prints "[STATUS] message" (read back from the captured output)
            self.fmu.instantiate(loggingOn=True)
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def _log3(self, env, status, category, message):
        self.log.append(message.decode())


    def messages(self) -> list[str]:
        if not self.v3:
            self.log += self.capfd.readouterr().out.splitlines()
        return self.log

    def vrs(self, name):
        if self.v3:
            return [self.vars[name].valueReference]
        if name in self.vars:
            return [self.vars[name].valueReference]
        i, out = 1, []
        while f"{name}[{i}]" in self.vars:
            out.append(self.vars[f"{name}[{i}]"].valueReference)
            i += 1
        return out

    def get(self, name):
        if self.v3:
            dims = self.vars[name].dimensions
            n = int(np.prod([int(d.start) for d in dims])) if dims else 1
            return np.array(self.fmu.getFloat64(self.vrs(name), nValues=n))
        return np.array(self.fmu.getReal(self.vrs(name)))

    def set(self, name, values):
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)(self.vrs(name), [float(v) for v in values])

    def inputs(self, k):
        t = k * H
        self.set("x", [0.8 * np.cos(3 * t), -0.5 + t, 0.3 * np.sin(t), 1.5])
        self.set("xd", [0.0, 0.1 * t, 0.0, 0.2])
        self.set("xd_dot", [0.0, 0.1, 0.0, 0.0])

    def do_step(self, k) -> int:
        try:
            self.fmu.doStep(k * H, H)
            return 0
        except FMICallException as exc:
            return exc.status

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


BAD = [("x", 1, float("nan"), "input x[2] = nan"), ("xd_dot", 2, float("inf"), "input xd_dot[3] = inf"),
       ("xd", 0, -float("inf"), "input xd[1] = -inf"),
       ("x", 0, 1e308, "output v[1] = -inf")]     # finite, but -k_e e overflows


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize("name, index, value, named", BAD)
def test_a_nonfinite_input_is_discarded_and_leaves_theta(limited, capfd, fmi, name, index, value, named):
    """Item 13: NaN, inf or an overflowing 1e308 on an input: outputs held (finite), doStep Discard naming the
    variable, θ̂ untouched; the run then continues exactly as a twin that never saw the bad value."""
    a, b = Driver(limited[fmi], "a", capfd), Driver(limited[fmi], "b", capfd)
    try:
        for k in range(40):
            for d in (a, b):
                d.inputs(k)
                u = d.get("u")
                assert d.do_step(k) == 0
        theta, norm = a.get("theta"), a.get("theta_norm")
        clipped_any = False
        # the bad value at step 40, twice (a repeated doStep is discarded again), then finite inputs
        for repeat in range(2):
            a.inputs(40)
            values = a.get(name)
            values[index] = value
            a.set(name, values)
            held = a.get("u")
            assert np.all(np.isfinite(held)) and np.array_equal(held, u)
            assert np.all(np.isfinite(a.get("v"))) and np.all(np.isfinite(a.get("phi_hat")))
            assert a.do_step(40) == 2                   # fmi2Discard / fmi3Discard
            assert np.array_equal(a.get("theta"), theta) and np.array_equal(a.get("theta_norm"), norm)
        log = a.messages()          # FMI 2.0: both instances' lines; only a saw a bad value
        assert any(named in m and "not finite" in m and "keep their last finite values" in m for m in log), log
        assert any("doStep at t = 0.04" in m and named in m and "discarded" in m for m in log), log
        for k in range(40, 200):
            for d in (a, b):
                d.inputs(k)
                u = d.get("u")
                assert np.all(np.isfinite(u))
                assert d.do_step(k) == 0
            clipped_any |= bool(np.any(b.get("clipped")))
            assert np.array_equal(a.get("u"), b.get("u"))
        assert np.array_equal(a.get("theta"), b.get("theta"))
    finally:
        a.close(), b.close()


def test_an_update_that_overflows_is_discarded(limited, capfd):
    """Item 13: a finite x of 5e306 gives a finite v but an update whose ‖θ̂‖² overflows: Discard, θ̂ kept."""
    a = Driver(limited["2.0"], "a", capfd)
    try:
        a.fmu.setBoolean([a.vars["freeze_saturated"].valueReference], [False])   # the clipped channel adapts too
        for k in range(5):
            a.inputs(k)
            assert a.do_step(k) == 0
        theta = a.get("theta")
        a.set("x", [5e306, -0.5, 0.0, 1.5])
        u = a.get("u")
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(a.get("v")))
        assert a.do_step(5) == 2
        assert np.array_equal(a.get("theta"), theta)
        assert any("update of theta overflowed" in m for m in a.messages()), a.log
        a.inputs(5)
        assert a.do_step(5) == 0 and np.all(np.isfinite(a.get("theta")))
    finally:
        a.close()


# ---------------------------------------------------------------- item 14: the output path, before compiling

@pytest.mark.parametrize("out, expected", [
    ("/proc/K.fmu", "/proc/K.fmu: cannot write in folder /proc (No such file or directory)"),
    ("/sys/K.fmu", "/sys/K.fmu: cannot write in folder /sys ("),
    ("{tmp}/no/such/K.fmu", "K.fmu: folder {tmp}/no/such does not exist"),
    ("{tmp}/folder.fmu", "{tmp}/folder.fmu: is a folder, expected the .fmu file to write"),
])
def test_an_output_that_cannot_be_written_is_refused_before_compiling(monkeypatch, tmp_path, out, expected):
    """Item 14: /proc and /sys gave tracebacks after compiling; now one line, exit 2, nothing compiled."""
    calls = _stub_compiler(monkeypatch)
    (tmp_path / "folder.fmu").mkdir()
    out, expected = out.format(tmp=tmp_path), expected.format(tmp=tmp_path)
    code, _, err = _cli("fmu", "export", "--out", out)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("lbkan-fmu: error: ") and expected in err
    assert calls == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.fmu"]      # no probe or partial file left


# ---------------------------------------------------------------- item 15: SIGINT / SIGTERM during the compile

import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _processes_mentioning(text: str, skip: int) -> list[int]:
    """Live processes (not zombies) whose command line contains ``text``, except ``skip``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == skip:
            continue
        try:
            if text.encode() in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:
            pass
    return found


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc to see the compiler")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_compile_kills_it_and_removes_the_temporaries(tmp_path, sig):
    """Item 15: the compiler's process group is killed, no export-* or compiler temporary stays, exit 130."""
    private = tmp_path / "tmp"
    private.mkdir()
    scenario = tmp_path / "wide.toml"        # 36 720 parameters: a compile of some seconds
    scenario.write_text("[controller.lbkan]\nwidths = [4, 60, 60, 4]\n")
    env = {**os.environ, "TMPDIR": str(private), "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "fmu", "export", str(scenario), "--out",
                             str(tmp_path / "K.fmu")], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path, preexec_fn=sigint_default)
    try:
        deadline = time.monotonic() + 300
        while not _processes_mentioning(str(private), proc.pid):     # the compiler's argv names the folder
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the compiler never started"
            time.sleep(0.02)
        compilers = _processes_mentioning(str(private), proc.pid)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] in ("lbkan-fmu: interrupted", f"lbkan-fmu: interrupted: signal {signal.Signals(sig).name}") \
        and "Traceback" not in err, err
    time.sleep(0.2)
    assert _processes_mentioning(str(private), proc.pid) == [], compilers
    assert [p.name for p in private.iterdir()] == []          # no export-* folder, no cc* temporary
    assert not (tmp_path / "K.fmu").exists() and not list(tmp_path.glob(".K.fmu.*"))


# ---------------------------------------------------------------- item 16: FMI 2.0, a full input_matrix, kind = "fmu"

def test_an_fmi2_export_with_a_full_input_matrix_runs_as_the_controller(limited):
    """Item 16: its input_matrix_inverse[1,1] … were not found (``no full input_matrix``); now the run is the
    Python run of the same scenario and seed."""
    from cosim.run.runner import execute

    scen = sc.Scenario().replace(run__duration=3.0, run__record_every=1, **EXPORTS["2.0"])
    py, rec_py, out_py, _ = execute(scen, 0)
    fm, rec_fm, out_fm, _ = execute(scen.replace(controller__kind="fmu", controller__fmu=str(limited["2.0"])), 0)
    assert out_py.status == out_fm.status == "truncated"
    a, b = rec_py.arrays(), rec_fm.arrays()
    assert py["clipped_samples"] > 0 and fm["clipped_samples"] == py["clipped_samples"]
    for key in ("u", "x", "theta_norm"):
        assert np.abs(a[key] - b[key]).max() <= 1e-10, key


def test_the_elements_of_a_matrix_are_read_row_major(tmp_path):
    """Item 16, without compiling: the reader takes ``input_matrix_inverse[r,c]`` in the exporter's order."""
    from fmpy import read_model_description

    from cosim.run.controller_fmu import real_elements
    from plants.fmu.variables import Resolver
    from lbkan_fmu.actuation import Actuation

    net = KAN((3, 3), grid_size=1, spline_order=1)
    act = Actuation(3, input_matrix=((2.0, 1.0, 0.0), (0.0, 4.0, 0.5), (0.25, 0.0, 1.0)))
    spec = ExportSpec(net, np.zeros(net.num_params), LawGains(), 1e-3, "2.0", actuation=act)
    xml = tmp_path / "modelDescription.xml"
    xml.write_text(generate.model_description(spec))
    md = read_model_description(str(xml))
    vrs = [e.var.valueReference for e in real_elements(xml, Resolver(xml, md, {}), "input_matrix_inverse")]
    start = {v.valueReference: float(v.start) for v in md.modelVariables if v.type == "Real" and v.start is not None}
    assert np.array_equal([start[vr] for vr in vrs], act.params.binv.ravel())
    assert len(real_elements(xml, Resolver(xml, md, {}), "x")) == 3
