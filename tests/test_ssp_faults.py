"""A component's FMI status in an SSP system: as for one FMU (Discard ends the run, Error fails it naming the
FMU), the other components closed, nothing left in the temporary folder; observed outputs of a component."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.loop.master import FAILED, TERMINATED, simulate
from lbkan_fmu.errors import RunError
from plants.ssp.system import SSPOptions, SSPPlant
from tests.fmu_plant_helpers import NegX, const_reference
from tests.ssp_text import CTRL, system_folder
from fmus.systems import actuator_system

H = 0.125


def faulty_system(tmp_path, fmu_dir, mode):
    ssd = system_folder(tmp_path, fmu_dir, actuator_system(plant="faulty_fmi2.fmu"),
                        names=("actuator_fmi2", "faulty_fmi2"))
    opts = SSPOptions(start_values={"plant.fault_mode": mode, "plant.fault_time": 0.5})
    return SSPPlant(ssd, CTRL["inputs"], CTRL["states"], options=opts)


@pytest.mark.parametrize("mode, status, fragment", [(1, TERMINATED, "fmi2DoStep returned Discard"),
                                                    (2, FAILED, "fmi2DoStep returned Error at t=0.5")])
def test_a_component_fault_ends_the_system_run_as_for_one_fmu(fmu_dir, tmp_path, tmp_root, mode, status, fragment):
    plant = faulty_system(tmp_path, fmu_dir, mode)
    try:
        out = simulate(plant, NegX(), const_reference(), 0.0, H, 100, x0=np.zeros(4))
    except RunError as exc:     # Error: the master lets it through (the runner records it as failed)
        assert status == FAILED and fragment in str(exc) and "faulty_fmi2.fmu" in str(exc)
    else:
        assert (out.status, out.t_end, out.steps) == (status, 0.5, 4) and fragment in out.message
    plant.close()
    assert list(tmp_root.iterdir()) == []


def test_an_ssp_zip_leaves_nothing_behind(fmu_dir, tmp_path, tmp_root):
    import zipfile

    ssp = tmp_path / "s.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", actuator_system())
        for n in ("actuator_fmi2", "four_state_fmi2"):
            zf.write(fmu_dir[n], f"{n}.fmu")
    with SSPPlant(ssp, CTRL["inputs"], CTRL["states"]) as plant:
        plant.reset()
        plant.step(0.0, 0.01, np.ones(4))
        assert list(tmp_root.iterdir())         # the extraction and the components' folders
    assert list(tmp_root.iterdir()) == []


def test_observe_records_a_component_output(fmu_dir, tmp_path):
    ssd = system_folder(tmp_path, fmu_dir)
    obs = [f"actuator.tau{i}" for i in range(1, 5)]
    with SSPPlant(ssd, CTRL["inputs"], CTRL["states"], options=SSPOptions(observe=obs)) as plant:
        assert plant.observe_groups == [(np.dtype(float), tuple(obs))]
        plant.reset()
        u = np.array([0.3, -0.7, 1.1, -0.2])
        plant.step(0.0, 0.01, u)
        assert np.array_equal(plant.observed(0.01)[0], 2.0 * u)
