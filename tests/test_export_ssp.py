"""``lbkan-fmu fmu export --ssp PLANT.fmu``: libcosim and fmpy's ``simulate_ssp`` run the written loop as it is.

The SSP holds the controller, the scenario's reference as a generated
component and the plant FMU (the project's four-state FMU, FMI 2.0 CS);
nothing feeds it from outside.  Each master's rms_e is within 5 % of our
run of the same scenario and seed (20 s, the same plant FMU in our loop),
and its trajectory is our loop replayed in that master's order (both are
Jacobi masters; see tests/test_export_masters.py for the one-controller
case): our plant adapter, the exported controller through fmpy's FMU2Slave (tests/fmu_access.py)
and our reference at the time the reference component is at.

- libcosim: the inputs connected during initialisation (x(0), xd(0), and
  the plant starts with the controller's u at those), then at step k every
  component steps from t_k = k h with the outputs of step k−1.
- fmpy.ssp: every connector starts at 0 (the controller's first step sees
  x = xd = ẋd = 0, the plant's first u is 0), time accumulated t += h, and
  the reference component's output after its step from T_k is xd(T_k + h).
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from cosim.cli import main
from cosim.config import scenario as sc
from cosim.run.build import setup
from cosim.run.runner import execute
from fmus.export.ssp import X0_RESOURCE
from tests.fmu_access import instance

DURATION, H = 20.0, 1e-3
X, U = ["x1", "x2", "x3", "x4"], ["u1", "u2", "u3", "u4"]

LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

log_output_level(CosimLogLevel.ERROR)
ssp, steps, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
ex = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=1_000_000)      # 1 ms in ns
last = CosimObserver.create_last_value()
ex.add_observer(last)
plant = {s.name.decode(): s.index for s in ex.slave_infos()}["plant"]
vr = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
xs = []
for k in range(steps):
    ex.step(1)
    xs.append(last.last_real_values(plant, [vr[f"x{i + 1}"] for i in range(4)]))
open(out, "w").write(json.dumps(xs))
"""


def _scenario_file(path, fmu, x0: str) -> str:
    path.write_text(f'[run]\nduration = {DURATION}\n\n[plant]\nkind = "fmu"\nfmu = "{fmu}"\n'
                    f'inputs = {json.dumps(U)}\nstates = {json.dumps(X)}\n{x0}\n')
    return str(path)


def _system_file(path, ssd) -> str:
    """The actuator ahead of the four-state FMU (the ``actuator_four_state.ssd`` that ``fmu build`` writes), coupled by Jacobi."""
    path.write_text(f'[run]\nduration = {DURATION}\n\n[plant]\nkind = "ssp"\nssd = "{ssd}"\ncoupling = "jacobi"\n'
                    f'inputs = {json.dumps(["actuator." + u for u in U])}\n'
                    f'states = {json.dumps(["plant." + x for x in X])}\n'
                    f'drift = {json.dumps([f"plant.f{i}" for i in range(1, 5)])}\nx0 = "fmu"\n')
    return str(path)


def _cli(*argv) -> tuple[int, str, str]:
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _loop(d, plant, x0: str, system: bool = False) -> dict:
    """The scenario (four-state FMU plant, or the ``system`` ``plant``), our run of seed 0 and the SSP
    ``fmu export --ssp`` wrote."""
    path = _system_file(d / "loop.toml", plant) if system else _scenario_file(d / "loop.toml", plant, x0)
    code, out, err = _cli("fmu", "export", path, "--ssp", str(plant), "--out", str(d / "loop.ssp"))
    assert code == 0, err
    assert "-> " + str(d / "loop.ssp") in out
    scen = sc.load(path)
    ours = execute(scen, 0)[0]
    with zipfile.ZipFile(d / "loop.ssp") as zf:
        zf.extract("resources/controller.fmu", d)
    return dict(scen=scen, ours=ours, ssp=d / "loop.ssp", controller=d / "resources" / "controller.fmu", dir=d)


@pytest.fixture(scope="module")
def own_x0(fmu_dir, tmp_path_factory):
    """x0 = "fmu": the plant starts from its own state (0), so no parameter reaches any master."""
    return _loop(tmp_path_factory.mktemp("ssp_own"), fmu_dir["four_state_fmi2"], 'x0 = "fmu"')


@pytest.fixture(scope="module")
def drawn_x0(fmu_dir, tmp_path_factory):
    """The default x(0), drawn from the seed (the paper's), bound to the plant's states in the SSP."""
    return _loop(tmp_path_factory.mktemp("ssp_drawn"), fmu_dir["four_state_fmi2"], "")


@pytest.fixture(scope="module")
def system(fmu_dir, tmp_path_factory):
    """The loop around the two-FMU plant (actuator τ = K u, then the four-state FMU), as a sub-system."""
    from fmus.systems import write_systems

    d = tmp_path_factory.mktemp("ssp_system")
    plant = write_systems(fmu_dir["four_state_fmi2"].parent, fmu_dir)["actuator_four_state.ssd"]
    return _loop(d, plant, "", system=True)


def _rms_e(x, ref) -> float:
    """Our metric (left sum over k = 0 … N−1) of the states x_k at t_k = k h."""
    xd = np.array([ref(k * H)[0].copy() for k in range(len(x))])
    return float(np.sqrt(np.mean(np.sum((x - xd) ** 2, axis=1))))


def _replay(loop, master: str) -> np.ndarray:
    """x_0 … x_N of our plant and reference with the exported controller in ``master``'s order (docstring)."""
    s = setup(loop["scen"], 0)
    ref = lambda t: np.concatenate([a.copy() for a in s.reference(t)])
    names = [f"{g}[{i + 1}]" for g in ("x", "xd", "xd_dot") for i in range(4)]
    x = s.plant.reset(s.x0).copy()
    xs = [x]
    try:
        with instance(loop["controller"], loop["dir"]) as c:
            inputs, outputs = [c.vr[v] for v in names], [c.vr[f"u[{i + 1}]"] for i in range(4)]
            if master == "libcosim":
                c.init(**dict(zip(names, np.concatenate([x, ref(0.0)]).tolist())))
                u_prev = c.get(*[f"u[{i + 1}]" for i in range(4)])
                for k in range(loop["scen"].run.n_steps):
                    t = k * H
                    c.fmu.setReal(inputs, list(np.concatenate([x, ref(t)])))
                    c.step(t, H)
                    u = np.array(c.fmu.getReal(outputs))
                    x = s.plant.step(t, H, u_prev).copy()
                    u_prev = u
                    xs.append(x)
            else:
                c.init()
                seen, u_prev, t = np.zeros(12), np.zeros(4), 0.0
                for _ in range(loop["scen"].run.n_steps):
                    c.fmu.setReal(inputs, list(seen))
                    c.step(t, H)
                    u = np.array(c.fmu.getReal(outputs))
                    x = s.plant.step(t, H, u_prev).copy()
                    seen = np.concatenate([x, ref(t + H)])
                    u_prev = u
                    t += H
                    xs.append(x)
    finally:
        s.plant.close()
    return np.array(xs)


def _libcosim(loop, tmp_path) -> np.ndarray:
    pytest.importorskip("libcosimpy")
    n = loop["scen"].run.n_steps
    (tmp_path / "run_libcosim.py").write_text(LIBCOSIM)
    # A crash inside libcosim must not take pytest down: its own process.
    res = subprocess.run([sys.executable, str(tmp_path / "run_libcosim.py"), str(loop["ssp"]), str(n),
                          str(tmp_path / "x.json")], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return np.array(json.loads((tmp_path / "x.json").read_text()))


@pytest.mark.slow
def test_libcosim_runs_the_written_ssp_as_it_is(own_x0, tmp_path):
    s = setup(own_x0["scen"], 0)
    x0, ref = s.plant.reset(None).copy(), s.reference
    s.plant.close()
    x = np.vstack([x0, _libcosim(own_x0, tmp_path)])
    n = own_x0["scen"].run.n_steps
    assert x.shape == (n + 1, 4)
    assert _rms_e(x[:n], ref) == pytest.approx(own_x0["ours"]["rms_e"], rel=0.05)
    assert np.abs(x - _replay(own_x0, "libcosim")).max() <= 1e-9


def _fmpy(loop, parameter_set=None, path="plant.") -> np.ndarray:
    from fmpy.ssp.simulation import simulate_ssp

    res = simulate_ssp(str(loop["ssp"]), stop_time=DURATION, step_size=H, parameter_set=parameter_set)
    assert len(res) == loop["scen"].run.n_steps
    return np.column_stack([res[f"{path}{v}"] for v in X])


@pytest.mark.slow
def test_fmpy_simulate_ssp_runs_the_written_ssp_as_it_is(own_x0):
    s = setup(own_x0["scen"], 0)
    x0, ref = s.plant.reset(None).copy(), s.reference
    s.plant.close()
    x = np.vstack([x0, _fmpy(own_x0)])
    n = own_x0["scen"].run.n_steps
    assert _rms_e(x[:n], ref) == pytest.approx(own_x0["ours"]["rms_e"], rel=0.05)
    assert np.abs(x - _replay(own_x0, "fmpy")).max() <= 1e-9


@pytest.mark.slow
def test_fmpy_simulate_ssp_with_the_drawn_x0_the_ssp_carries(drawn_x0):
    """fmpy applies no binding of the SSD, only the parameter set it is handed: the SSP's own x0.ssv."""
    from fmpy.ssp.ssd import read_ssv

    s = setup(drawn_x0["scen"], 0)
    x0, ref = np.array(s.x0), s.reference
    s.plant.close()
    assert np.abs(x0).max() > 1.0               # drawn from U(-8, 8): not the FMU's own 0
    x = np.vstack([x0, _fmpy(drawn_x0, read_ssv(str(drawn_x0["ssp"]), X0_RESOURCE))])
    n = drawn_x0["scen"].run.n_steps
    assert _rms_e(x[:n], ref) == pytest.approx(drawn_x0["ours"]["rms_e"], rel=0.05)
    assert np.abs(x - _replay(drawn_x0, "fmpy")).max() <= 1e-9


def _refused(tmp_path, scenario_text: str, plant, out="loop.ssp", *extra) -> str:
    """``fmu export SCENARIO --ssp PLANT``: exit 2, one line on stderr, nothing written; the line."""
    path = tmp_path / "s.toml"
    path.write_text(scenario_text)
    code, out_text, err = _cli("fmu", "export", str(path), "--ssp", str(plant), "--out", str(tmp_path / out), *extra)
    assert (code, out_text) == (2, "")
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / out).exists()
    return err.strip()


def _fmu_plant(fmu, rest: str = "") -> str:
    return (f'[plant]\nkind = "fmu"\nfmu = "{fmu}"\ninputs = {json.dumps(U)}\nstates = {json.dumps(X)}\n{rest}')


def test_a_plant_that_is_neither_fmu_nor_ssp_is_refused(fmu_dir, tmp_path):
    plant = tmp_path / "plant.zip"
    plant.write_bytes(b"PK")
    err = _refused(tmp_path, _fmu_plant(fmu_dir["four_state_fmi2"]), plant)
    assert err == f"lbkan-fmu: error: --ssp {plant}: expected the plant as a .fmu file (or .ssp), got .zip"


def test_a_controller_kind_without_c_export_is_refused(fmu_dir, tmp_path):
    err = _refused(tmp_path, '[controller]\nkind = "lqr"\n\n' + _fmu_plant(fmu_dir["four_state_fmi2"]),
                   fmu_dir["four_state_fmi2"])
    assert err == ("lbkan-fmu: error: cannot export controller 'lqr': the C generator covers the Lyapunov-based "
                   "controllers lbkan, lbdnn, lblstm")


@pytest.mark.parametrize("case", ["builtin", "fmi3", "not_zip", "out", "noise", "fmi_flag"])
def test_what_the_loop_ssp_cannot_carry_is_refused(case, fmu_dir, tmp_path):
    fmu = fmu_dir["four_state_fmi2"]
    text, plant, out, extra = _fmu_plant(fmu), fmu, "loop.ssp", ()
    if case == "builtin":
        text = "[plant]\nkind = \"four_state\"\n"
        want = "[plant] kind = 'four_state': fmu export --ssp wires the controller to the plant FMU as [plant] names it"
    elif case == "fmi3":
        plant = fmu_dir["four_state_fmi3"]
        want = f"--ssp {plant}: the SSP masters (libcosim, fmpy.ssp) run FMI 2.0 co-simulation FMUs; this is FMI 3.0"
    elif case == "not_zip":
        plant = tmp_path / "broken.fmu"
        plant.write_text("not a zip")
        want = f"--ssp {plant}: not a readable FMU ("
    elif case == "out":
        out = "loop.fmu"
        want = f"{tmp_path / out}: the output file must end in .ssp"
    elif case == "noise":
        text = "[run]\nmeasurement_noise = 0.01\n\n" + text
        want = "[run] measurement_noise: the exported loop's SSP has no measurement noise"
    else:
        extra = ("--fmi", "3")
        want = "--ssp writes FMI 2.0 components (what the SSP masters run): leave out --fmi 3"
    assert _refused(tmp_path, text, plant, out, *extra).startswith("lbkan-fmu: error: " + want)


@pytest.mark.slow
def test_fmpy_runs_the_loop_of_a_system_plant_and_our_jacobi_replays_it_bit_for_bit(system):
    """``--ssp`` a two-FMU plant (FMI 2.0 CS, no connection transformation), its components in the sub-system
    ``plant``: simulate_ssp runs it as it is, and our ``coupling = "jacobi"`` system plant, replayed in fmpy's
    order, gives its states bit for bit."""
    with zipfile.ZipFile(system["ssp"]) as zf:
        names = zf.namelist()
    assert {"resources/plant/actuator.fmu", "resources/plant/plant.fmu"} <= set(names)
    s = setup(system["scen"], 0)
    x0, ref = s.plant.reset(None).copy(), s.reference
    s.plant.close()
    x = np.vstack([x0, _fmpy(system, path="plant.plant.")])
    n = system["scen"].run.n_steps
    assert _rms_e(x[:n], ref) == pytest.approx(system["ours"]["rms_e"], rel=0.05)
    replay = _replay(system, "fmpy")
    assert np.array_equal(x, replay)
    assert np.abs(replay - _replay(system, "libcosim")).max() > 1e-3     # the order matters: it is fmpy's


def test_a_system_plant_the_loop_ssp_cannot_write_is_refused(fmu_dir, tmp_path):
    """A connection with a linear transformation; a plant file that does not match ``[plant] kind``."""
    from tests.ssp_text import HEAD, component, connection, ssp_scenario, system_folder

    n = range(1, 5)
    text = (HEAD.format(version="1.0") + '<ssd:System name="s"><ssd:Elements>'
            + component("actuator", "actuator_fmi2.fmu", [f"u{i}" for i in n], [f"tau{i}" for i in n])
            + component("plant", "four_state_fmi2.fmu", [f"u{i}" for i in n], [f"x{i}" for i in n])
            + "</ssd:Elements><ssd:Connections>"
            + "".join(connection("actuator", f"tau{i}", "plant", f"u{i}",
                                 '<ssd:LinearTransformation factor="2.0" offset="0.0"/>' if i == 2 else "")
                      for i in n)
            + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>\n")
    ssd = system_folder(tmp_path, fmu_dir, text)
    scen = ssp_scenario(tmp_path / "s.toml", ssd, DURATION)
    code, out, err = _cli("fmu", "export", str(scen), "--ssp", str(ssd), "--out", str(tmp_path / "loop.ssp"))
    assert (code, out) == (2, "") and len(err.strip().splitlines()) == 1
    assert err.strip() == (f"lbkan-fmu: error: --ssp {ssd}: the connection actuator.tau2 -> plant.u2 has a linear "
                           f"transformation or unit conversion, which the loop's SSP does not write")
    assert not (tmp_path / "loop.ssp").exists()
    err = _refused(tmp_path, scen.read_text(), fmu_dir["four_state_fmi2"])
    assert err == (f"lbkan-fmu: error: --ssp {fmu_dir['four_state_fmi2']}: [plant] kind = 'ssp' names the "
                   f"variables of an SSP system; give a .ssp or .ssd plant")


def test_x0_to_start_values_of_outputs_is_warned_of(drawn_x0, tmp_path, caplog):
    """libcosim applies no SSV value to an output: the export says so, and names the way out."""
    from cosim.run.export_ssp import export_loop_ssp

    with caplog.at_level("WARNING", logger="cosim.run.export_ssp"):
        export_loop_ssp(drawn_x0["scen"], drawn_x0["scen"].plant.fmu, tmp_path / "again.ssp")
    assert [r.getMessage() for r in caplog.records] == [
        "x(0) goes to the start values of the plant's outputs x1, x2, x3, x4: libcosim applies no parameter value "
        "to an output (the plant starts there from its own initial state), fmpy.ssp does (its parameter_set); for "
        "both, name parameters in [plant] x0_parameters or set x0 = \"fmu\""]
    with zipfile.ZipFile(tmp_path / "again.ssp") as zf:
        bound = zf.read("resources/plant.ssv").decode()
    assert 'name="x1"' in bound and "plant.x1" not in bound      # names as the bound plant sees them
