"""Two components sharing an FMU that can be instantiated only once per process (plants/ssp/instance_process.py).

A copy of the project's FMU with ``canBeInstantiatedOnlyOncePerProcess="true"`` written into its
modelDescription.xml, two instances of it in one SSD: the second runs in a child process, the first
in the run's. The run equals the same system without the flag (every component in-process) bit for
bit under Lb-KAN, both couplings; the compiled system loop falls back to the generic master and says
why; the child's pid is not ours and is gone after the run; a child's Error, Discard or crash
(``abort()``) ends the run as the in-process component's does, the component named, the CLI's exit
code the same; model exchange with the flag is refused in one line.
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.config import scenario as sc
from cosim.loop.master import FAILED, TERMINATED, simulate
from cosim.run.runner import execute
from lbkan_fmu.errors import ConfigError, RunError
from plants.ssp.instance_process import UNFIT
from plants.ssp.system import SSPOptions, SSPPlant
from tests.fmu_plant_helpers import NegX, const_reference
from tests.ssp_text import HEAD, component, connection
from tests.test_fmu_compiled import _both, assert_same, companion_arrays

ROOT = Path(__file__).resolve().parents[1]
N = range(1, 5)
FLAG = 'canBeInstantiatedOnlyOncePerProcess="true"'


def flagged(src: Path, dst: Path) -> Path:
    """A copy of the FMU ``src`` whose CoSimulation and ModelExchange elements set the flag."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(r"<(CoSimulation|ModelExchange) ", rf"<\1 {FLAG} ", data.decode())
                assert n >= 1
                data = text.encode()
            zout.writestr(item, data)
    return dst


def chain(folder: Path, first: str, second: str, fmu: str, tail: str | None = None, tail_fmu: str = "",
          implementation: str = "CoSimulation") -> Path:
    """``first`` -> ``second`` (both instances of ``fmu``, outputs ``tau``/``x`` to inputs ``u``), then ``tail``."""
    out = "tau" if tail else "x"
    elems = [component(first, fmu, [f"u{i}" for i in N], [f"{out}{i}" for i in N], implementation),
             component(second, fmu, [f"u{i}" for i in N], [f"{out}{i}" for i in N], implementation)]
    conns = [connection(first, f"{out}{i}", second, f"u{i}") for i in N]
    if tail:
        elems.append(component(tail, tail_fmu, [f"u{i}" for i in N], [f"x{i}" for i in N] + [f"f{i}" for i in N]))
        conns += [connection(second, f"tau{i}", tail, f"u{i}") for i in N]
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(HEAD.format(version="1.0") + '<ssd:System name="s"><ssd:Elements>' + "".join(elems)
                   + "</ssd:Elements><ssd:Connections>" + "".join(conns)
                   + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>\n", encoding="utf-8")
    return ssd


def gains(tmp_path: Path, fmu_dir, flag: bool) -> Path:
    """act1 (K = 2) -> act2 (K = 1.5) -> plant (four_state_fmi2); the actuators one FMU file, flagged or not."""
    folder = tmp_path / ("flagged" if flag else "plain")
    folder.mkdir()
    (folder / "plant.fmu").write_bytes(fmu_dir["four_state_fmi2"].read_bytes())
    src = fmu_dir["actuator_fmi2"]
    flagged(src, folder / "act.fmu") if flag else (folder / "act.fmu").write_bytes(src.read_bytes())
    return chain(folder, "act1", "act2", "act.fmu", "plant", "plant.fmu")


def scenario(tmp_path: Path, ssd: Path, coupling: str, duration: float = 1.0) -> sc.Scenario:
    """scenarios/ssp_actuator.toml's run (Lb-KAN, the paper's reference) on the two-gain system ``ssd``."""
    q = lambda names: "[" + ", ".join(f'"{n}"' for n in names) + "]"
    path = ssd.parent / f"{coupling}.toml"
    path.write_text(f'[run]\nduration = {duration}\nrecord_every = 1\nsnapshot_every = 0.25\n\n[plant]\n'
                    f'kind = "ssp"\nssd = "{ssd}"\ncoupling = "{coupling}"\n'
                    f'inputs = {q(f"act1.u{i}" for i in N)}\nstates = {q(f"plant.x{i}" for i in N)}\n'
                    f'drift = {q(f"plant.f{i}" for i in N)}\n\n[plant.start_values]\n"act1.K" = 2.0\n'
                    '"act2.K" = 1.5\n')
    return sc.load(path)


def started(caplog) -> dict[str, int]:
    """``{component: pid}`` of the children started (their INFO line)."""
    out = {}
    for r in caplog.records:
        m = re.fullmatch(r"SSP component '(\w+)' \(\S+\) runs in process (\d+)", r.getMessage())
        if m:
            out[m.group(1)] = int(m.group(2))
    return out


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_second_instance_in_its_own_process_equals_all_in_process_bit_for_bit(fmu_dir, tmp_path, caplog,
                                                                                  coupling):
    plain = _both(scenario(tmp_path, gains(tmp_path, fmu_dir, False), coupling))      # compiled, generic
    assert (plain[0][0]["loop"], plain[1][0]["loop"]) == ("fmu-compiled", "generic")
    with caplog.at_level(logging.INFO, logger="plants.ssp.instance_process"):
        summary, rec, outcome, s = execute(scenario(tmp_path, gains(tmp_path, fmu_dir, True), coupling), 0)
    run = (summary, {**rec.arrays(), **companion_arrays(rec)}, rec.snapshots(), outcome, s.controller.get_params())
    assert outcome.status == "truncated" and outcome.steps == 1000
    assert_same(run, plain[1])
    assert_same(run, plain[0])
    pids = started(caplog)
    assert list(pids) == ["act2"]           # the first instance stayed in this process
    assert pids["act2"] != os.getpid() and gone(pids["act2"])     # another process, reaped after the run


def test_the_compiled_system_loop_falls_back_with_its_reason(fmu_dir, tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="cosim.run.runner"):
        summary, _, outcome, _ = execute(scenario(tmp_path, gains(tmp_path, fmu_dir, True), "gauss-seidel", 0.1), 0)
    assert outcome.status == "truncated"
    assert summary["loop"] == "generic"
    assert summary["loop_reason"] == f"SSP component 'act2' (act.fmu): {UNFIT}"
    assert any("generic loop, not the compiled one" in r.getMessage() for r in caplog.records)


def faulty_pair(tmp_path: Path, fmu_dir, flag: bool, mode: int) -> Path:
    """a (faulty_fmi2, no fault) -> b (faulty_fmi2, fault ``mode`` at t = 0.5), a.x_i -> b.u_i; a scenario file."""
    folder = tmp_path / ("flagged" if flag else "plain")
    folder.mkdir()
    src = fmu_dir["faulty_fmi2"]
    flagged(src, folder / "faulty.fmu") if flag else (folder / "faulty.fmu").write_bytes(src.read_bytes())
    ssd = chain(folder, "a", "b", "faulty.fmu")
    q = lambda names: "[" + ", ".join(f'"{n}"' for n in names) + "]"
    path = folder / "run.toml"
    path.write_text(f'[run]\nduration = 1.0\n\n[plant]\nkind = "ssp"\nssd = "{ssd}"\n'
                    f'inputs = {q(f"a.u{i}" for i in N)}\nstates = {q(f"b.x{i}" for i in N)}\n\n'
                    f'[plant.start_values]\n"b.fault_mode" = {mode}\n"b.fault_time" = 0.5\n')
    return path


def cli(*args, cwd):
    env = {**os.environ, "TMPDIR": str(cwd), "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


@pytest.mark.parametrize("mode,status,fragment", [
    (1, TERMINATED, "fmi2DoStep returned Discard at t=0.5"),
    (2, FAILED, "fmi2DoStep returned Error at t=0.5"),
    (3, FAILED, "fmi2DoStep returned Fatal at t=0.5"),
    (5, FAILED, "SSP component 'b' (faulty.fmu): its process (pid {pid}) was killed by SIGABRT while stepping "
                "at t=0.5")])
def test_a_failing_child_ends_the_run_as_an_in_process_component_naming_it(fmu_dir, tmp_path, caplog, mode, status,
                                                                           fragment):
    def run(flag):
        scen = sc.load(faulty_pair(tmp_path, fmu_dir, flag, mode))
        p = scen.plant
        plant = SSPPlant(p.system_file, p.inputs, p.states, options=SSPOptions(start_values=dict(p.start_values)))
        try:
            out = simulate(plant, NegX(), const_reference(), 0.0, 0.125, 100, x0=np.zeros(4))
            return out.status, out.t_end, out.message
        except RunError as exc:
            return FAILED, None, str(exc)
        finally:
            plant.close()

    with caplog.at_level(logging.INFO, logger="plants.ssp.instance_process"):
        got = run(True)
    pid = started(caplog)["b"]
    assert got[0] == status and fragment.format(pid=pid) in got[2], got
    assert gone(pid)
    if mode == 5:       # in one process the abort() would end the run's process: the CLI reports that below
        return
    inproc = run(False)
    assert (got[0], got[1]) == inproc[:2]
    assert got[2] == f"SSP component 'b': {inproc[2]}".replace("/plain/", "/flagged/")    # the same line, named


@pytest.mark.parametrize("mode", [2, 5])
def test_the_cli_exit_code_of_a_failing_child_is_the_in_process_one(fmu_dir, tmp_path, mode):
    codes = {}
    for flag in (False, True):
        res = cli("run", str(faulty_pair(tmp_path, fmu_dir, flag, mode)), "--out", f"r{flag}", cwd=tmp_path)
        codes[flag] = res.returncode
        if flag:
            assert len(res.stderr.strip().splitlines()) == 1, res.stderr
            assert "SSP component 'b'" in res.stderr, res.stderr
            summary = json.loads((tmp_path / "rTrue" / "summary.json").read_text())
            assert summary["status"] == "failed"
    assert codes[True] == codes[False] == 1


def test_model_exchange_with_the_flag_is_refused_in_one_line(fmu_dir, tmp_path):
    folder = tmp_path / "me"
    folder.mkdir()
    flagged(fmu_dir["four_state_fmi2"], folder / "p.fmu")
    ssd = chain(folder, "p1", "p2", "p.fmu", implementation="ModelExchange")
    with pytest.raises(ConfigError) as err:
        SSPPlant(ssd, [f"p1.u{i}" for i in N], [f"p2.x{i}" for i in N])
    assert str(err.value) == (f"SSP {ssd}: component 'p2' shares p.fmu with 'p1' and the FMU can be instantiated "
                              "only once per process; a component in a process of its own runs co-simulation "
                              "only, not model exchange")


def test_a_killed_child_is_a_run_error_naming_the_component_and_close_still_works(fmu_dir, tmp_path, caplog):
    ssd = gains(tmp_path, fmu_dir, True)
    with caplog.at_level(logging.INFO, logger="plants.ssp.instance_process"):
        plant = SSPPlant(ssd, [f"act1.u{i}" for i in N], [f"plant.x{i}" for i in N])
    pid = started(caplog)["act2"]
    try:
        plant.reset(np.zeros(4))
        u = np.array([0.5, -1.0, 0.25, 2.0])
        y = plant.step(0.0, 0.01, u).copy()
        assert np.all(y != 0.0)          # the proxied gain passed its values on: the plant moved
        os.kill(pid, signal.SIGKILL)
        want = (f"SSP component 'act2' (act.fmu): its process (pid {pid}) was killed by SIGKILL while stepping "
                "at t=0.01")
        with pytest.raises(RunError) as err:
            plant.step(0.01, 0.01, u)
        assert str(err.value) == want
        assert gone(pid)                 # waited for: no zombie left
        with pytest.raises(RunError) as again:
            plant.step(0.02, 0.01, u)
        assert str(again.value) == want
    finally:
        plant.close()
    plant.close()       # idempotent


def test_close_reaps_the_child(fmu_dir, tmp_path, caplog, tmp_root):
    with caplog.at_level(logging.INFO, logger="plants.ssp.instance_process"):
        with SSPPlant(gains(tmp_path, fmu_dir, True), [f"act1.u{i}" for i in N], [f"plant.x{i}" for i in N]) as p:
            p.reset()
            p.step(0.0, 0.01, np.ones(4))
            pid = started(caplog)["act2"]
            assert not gone(pid) and list(tmp_root.iterdir())      # alive; its FMU extracted in our temp folder
    assert gone(pid) and list(tmp_root.iterdir()) == []


def test_fmu_info_marks_the_component_in_its_own_process(fmu_dir, tmp_path):
    from plants.ssp.info import format_system_info, system_info

    info = system_info(gains(tmp_path, fmu_dir, True))
    assert [(c["name"], c["own_process"]) for c in info["components"]] == [("act1", False), ("act2", True),
                                                                           ("plant", False)]
    marked = [line.split()[0] for line in format_system_info(info).splitlines() if "[own process" in line]
    assert marked == ["act2"]


def _exited(pid: int) -> bool:
    """Gone, or a zombie left to whoever adopted it (the child ended; reaping it is not ours to do)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (FileNotFoundError, ProcessLookupError):
        return True


def test_the_child_ends_by_itself_when_the_parent_dies_without_closing(fmu_dir, tmp_path):
    ssd = gains(tmp_path, fmu_dir, True)
    code = ("import os, logging, numpy as np\n"
            "logging.basicConfig(level=logging.INFO, format='%(message)s')\n"
            "from plants.ssp.system import SSPPlant\n"
            f"p = SSPPlant({str(ssd)!r}, ['act1.u1', 'act1.u2', 'act1.u3', 'act1.u4'], "
            "['plant.x1', 'plant.x2', 'plant.x3', 'plant.x4'])\n"
            "p.reset(); p.step(0.0, 0.01, np.ones(4))\n"
            "os._exit(0)\n")        # no close(), no atexit: only the socket's end-of-file tells the child
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path)})
    assert res.returncode == 0, res.stderr
    pid = int(re.search(r"SSP component 'act2' \(act.fmu\) runs in process (\d+)", res.stderr).group(1))
    for _ in range(300):
        if _exited(pid):
            break
        time.sleep(0.1)
    assert _exited(pid)
