"""SSP systems of co-simulation FMUs in the compiled FMU loop (plants/ssp/system_kernels.py) against the generic master.

The generic master (:meth:`SSPPlant.step` on its FMUPlant components) is the reference: the recorded rows,
θ̂ snapshots, final θ̂ and the outcome are the same bit for bit on scenarios/ssp_actuator.toml under Lb-KAN,
both couplings; a connection's linear transformation is applied in the kernel; a sub-system of CS FMUs
(FMI 2.0 and 3.0 together) runs compiled; model exchange falls back to the generic master and says so; a
component's Discard or Error ends the run as in the generic master.
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from cosim.config import scenario as sc
from cosim.run.runner import execute
from fmus.systems import actuator_system
from tests.ssp_text import HEAD, component, connection, nested_me, system_folder
from tests.test_fmu_compiled import _both, assert_same

ROOT = Path(__file__).resolve().parents[1]
N = range(1, 5)
#: The lines of the scenario naming the controller's variables (and the actuator's gain, its FMU's start value).
NAMES = ("inputs", "states", "drift", '"actuator.K"')


def actuator_scenario(tmp_path, ssd: Path, duration: float = 1.0, extra: str = "", drop=()) -> sc.Scenario:
    """scenarios/ssp_actuator.toml as it is (Lb-KAN, the paper's reference), on ``ssd``, ``duration`` s,
    ``extra`` lines in its [plant] table and its lines starting with one of ``drop`` left out."""
    text = (ROOT / "scenarios" / "ssp_actuator.toml").read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith(tuple(drop))) + "\n"
    text = text.replace('ssd = "../fmus-build/actuator_four_state.ssd"', f'ssd = "{ssd}"')
    text = text.replace("duration = 20.0", f"duration = {duration}\nrecord_every = 1\nsnapshot_every = 0.25")
    assert f'ssd = "{ssd}"' in text and f"duration = {duration}" in text
    if extra:
        text = text.replace("[plant.start_values]", extra + "\n[plant.start_values]")
    path = tmp_path / "ssp.toml"
    path.write_text(text)
    return sc.load(path)


def both_compiled_and_generic(scen):
    compiled, generic = _both(scen)
    assert (compiled[0]["loop"], compiled[0]["loop_reason"]) == ("fmu-compiled", "")
    assert generic[0]["loop"] == "generic"
    return compiled, generic


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_compiled_system_is_the_generic_master_bit_for_bit(fmu_dir, tmp_path, coupling):
    ssd = system_folder(tmp_path, fmu_dir)
    scen = actuator_scenario(tmp_path, ssd, extra=f'coupling = "{coupling}"', drop=("coupling",))
    assert scen.plant.coupling == coupling
    compiled, generic = both_compiled_and_generic(scen)
    assert compiled[3].status == "truncated" and compiled[3].steps == 1000
    assert_same(compiled, generic)


def two_fmu_ssd(first_connection_extra: str) -> str:
    """actuator -> plant (four_state_fmi2), tau_i -> u_i, the first connection with ``first_connection_extra``."""
    return (HEAD.format(version="1.0") + '<ssd:System name="s"><ssd:Elements>'
            + component("actuator", "actuator_fmi2.fmu", [f"u{i}" for i in N], [f"tau{i}" for i in N])
            + component("plant", "four_state_fmi2.fmu", [f"u{i}" for i in N],
                        [f"x{i}" for i in N] + [f"f{i}" for i in N])
            + "</ssd:Elements><ssd:Connections>"
            + connection("actuator", "tau1", "plant", "u1", first_connection_extra)
            + "".join(connection("actuator", f"tau{i}", "plant", f"u{i}") for i in range(2, 5))
            + "</ssd:Connections></ssd:System></ssd:SystemStructureDescription>\n")


def test_a_connection_transformation_is_applied_in_the_kernel(fmu_dir, tmp_path):
    ssd = system_folder(tmp_path, fmu_dir, two_fmu_ssd('<ssc:LinearTransformation factor="0.5" offset="0.25"/>'))
    scen = actuator_scenario(tmp_path, ssd, duration=0.5)
    compiled, generic = both_compiled_and_generic(scen)
    assert_same(compiled, generic)
    plain = both_compiled_and_generic(actuator_scenario(tmp_path, system_folder(tmp_path / "p", fmu_dir),
                                                        duration=0.5))[0]
    assert compiled[1]["x"][1:].tolist() != plain[1]["x"][1:].tolist()     # the transformation did act


def test_a_sub_system_of_fmi2_and_fmi3_cs_components_runs_compiled(fmu_dir, tmp_path):
    """nested_me's shape (root -> sub -> actuator -> plant -> sub -> root), the plant FMI 3.0 co-simulation."""
    text = nested_me().replace('implementation="ModelExchange"', 'implementation="CoSimulation"')
    ssd = system_folder(tmp_path, fmu_dir, text, resources=True)
    ctrl = ('inputs = [' + ", ".join(f'"cmd{i}"' for i in N) + ']\nstates = [' + ", ".join(f'"y{i}"' for i in N)
            + ']\ndrift = [' + ", ".join(f'"sub.plant.f{i}"' for i in N) + ']')
    scen = actuator_scenario(tmp_path, ssd, duration=0.5, extra=ctrl, drop=NAMES)
    assert_same(*both_compiled_and_generic(scen))


def test_model_exchange_components_fall_back_to_the_generic_master_and_say_why(fmu_dir, tmp_path, caplog):
    ssd = system_folder(tmp_path, fmu_dir, nested_me(), resources=True)
    ctrl = ('inputs = [' + ", ".join(f'"cmd{i}"' for i in N) + ']\nstates = [' + ", ".join(f'"y{i}"' for i in N)
            + ']\ndrift = [' + ", ".join(f'"sub.plant.f{i}"' for i in N) + ']')
    scen = actuator_scenario(tmp_path, ssd, duration=0.25, extra=ctrl, drop=NAMES)
    with caplog.at_level(logging.WARNING, logger="cosim.run.runner"):
        summary, _, outcome, _ = execute(scen, 0)
    assert outcome.status == "truncated" and outcome.steps == 250
    assert summary["loop"] == "generic"
    assert summary["loop_reason"] == "model-exchange components in the SSP system (integrated by the generic " \
                                     "master's RK4)"
    assert any("generic loop, not the compiled one" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("mode,status,fragment", [(1, "terminated", "fmi2DoStep returned Discard at t=0.5"),
                                                  (2, "failed", "fmi2DoStep returned Error at t=0.5")])
def test_a_component_fault_ends_the_compiled_run_as_the_generic_one(fmu_dir, tmp_path, mode, status, fragment):
    ssd = system_folder(tmp_path, fmu_dir, actuator_system(plant="faulty_fmi2.fmu"),
                        names=("actuator_fmi2", "faulty_fmi2"))
    actuator_scenario(tmp_path, ssd, drop=("drift",))     # the faulty plant has no drift outputs
    path = tmp_path / "ssp.toml"        # its fault in [plant.start_values], the file's last table
    path.write_text(path.read_text() + f'"plant.fault_mode" = {mode}\n"plant.fault_time" = 0.5\n')
    compiled, generic = both_compiled_and_generic(sc.load(path))
    assert compiled[3].status == status and fragment in compiled[3].message, compiled[3].message
    assert compiled[0]["t_end"] == generic[0]["t_end"]
    assert_same(compiled, generic)
