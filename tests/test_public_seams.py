"""The public seams the compiled loops use instead of the FMU plant's and the controllers' private parts.

``FMUPlant.kernel_plan()`` / ``compiled_unfit()``, the status policy's kernel vocabulary
(``kernel_warnings``, ``kernel_status``), ``FMUPlant.solver`` and ``LyapunovController.u``: each
gives what the private attributes gave (the tests may look at those; the packages may not,
tests/test_layering.py).
"""

from __future__ import annotations

import ctypes
import logging

import numpy as np
import pytest

from lbkan_fmu.errors import PlantTerminated, RunError
from plants.fmu import binding as fmi
from plants.fmu.compiled import C_DO_STEP, C_SET_U
from plants.fmu.plant import FMUPlant, FMUPlantOptions
from tests.fmu_plant_helpers import F, U, X, X0, four_state


def test_kernel_plan_needs_a_running_fmu(fmu_dir):
    with four_state(fmu_dir) as plant:
        with pytest.raises(RuntimeError, match=r"four_state_fmi2\.fmu: kernel_plan\(\) needs a running FMU "
                                               r"\(call reset\(\)\)"):
            plant.kernel_plan()


@pytest.mark.parametrize("name", ["four_state_fmi2", "four_state_fmi3"])
def test_the_model_exchange_plan_points_at_the_solvers_own_buffers(fmu_dir, name):
    with four_state(fmu_dir, name, kind="me") as plant:
        plant.reset(X0)
        assert plant.compiled_unfit() == ""
        cf = plant.kernel_plan()
        me = plant.solver
        assert me is plant._me and me is not None
        names = ("x", "xs", "k1", "k2", "k3", "k4")
        assert cf.plan.addr.tolist() == [ctypes.addressof(me._c[k]) for k in names]
        assert cf.plan.me == 1 and cf.plan.nx == 4 and cf.plan.c == plant._b.c
        assert cf.plan.last_addr == 0         # no lastSuccessfulTime out-argument in model exchange


def test_the_fmi3_plan_points_at_the_last_successful_time(fmu_dir):
    with four_state(fmu_dir, "four_state_fmi3") as plant:
        plant.reset(X0)
        cf = plant.kernel_plan()
        assert plant._b.last_time is not None
        assert cf.plan.last_addr == ctypes.addressof(plant._b.last_time)
        assert plant.solver is None and cf.plan.me == 0
    with four_state(fmu_dir) as plant:         # FMI 2.0: fmi2GetRealStatus, no out-argument
        plant.reset(X0)
        assert plant.kernel_plan().plan.last_addr == 0


def test_compiled_unfit_names_the_feature(fmu_dir):
    with FMUPlant(fmu_dir["four_state_fmi2"], U, X, F, options=FMUPlantOptions(observe=("f1",))) as plant:
        assert plant.compiled_unfit() == "observed FMU outputs ([plant] observe)"


def test_kernel_warnings_and_status_are_the_policys_messages(fmu_dir, tmp_path, caplog):
    log = tmp_path / "fmu.log"
    with four_state(fmu_dir, log_file=log) as plant:
        plant.reset(X0)
        names = plant.kernel_plan().names
        with caplog.at_level(logging.WARNING, logger="plants.fmu.plant"):
            plant.kernel_warnings(names, np.array([[C_SET_U, 0.25], [C_DO_STEP, 0.5], [C_DO_STEP, 9.0]]), 2)
        said = [r.getMessage() for r in caplog.records if "returned Warning" in r.getMessage()]
        assert said == [f"FMU {plant.path}: fmi2SetReal returned Warning at t=0.25",
                        f"FMU {plant.path}: fmi2DoStep returned Warning at t=0.5"]
        assert log.read_text().count("returned Warning") == 2
        with pytest.raises(RunError, match=r"four_state_fmi2\.fmu: fmi2DoStep returned Error at t=0\.5$"):
            plant.kernel_status(names, np.int64(fmi.ERROR), np.int64(C_DO_STEP), np.float64(0.5), np.int64(1))
        with pytest.raises(RuntimeError, match="after the run ended"):
            plant.step(0.5, 0.125, np.zeros(4))
        plant.reset(X0)     # instantiated again
        with pytest.raises(PlantTerminated) as ended:
            plant.kernel_status(names, fmi.DISCARD, C_DO_STEP, 0.75, 0)
        assert ended.value.t == 0.75 and ended.value.reason == "fmi2DoStep returned Discard at t=0.75"


def test_the_controllers_output_buffer_and_where_the_limits_go_are_public():
    from lbkan_fmu.actuation import Actuation
    from lbkan_fmu.actuation_kernels import ActuatedController
    from lbkan_fmu.controller import LbKANController
    from lbkan_fmu.networks.kan import KAN

    kan = KAN((4, 4, 4))
    ctrl = LbKANController(kan, 1e-3, kan.init_params(np.random.default_rng(1), -0.5, 0.5))
    ctrl.reset()
    u = ctrl.step(0.0, np.array([0.1, 0.2, 0.3, 0.4]), np.zeros(4), np.zeros(4))
    assert u is ctrl.u and u is ctrl._u
    assert ActuatedController(ctrl, Actuation(4)).limits_inside is True


class _Plain:
    name, n = "plain", 4


def test_a_controller_without_an_actuated_step_gets_its_limits_after_it():
    from lbkan_fmu.actuation import Actuation
    from lbkan_fmu.actuation_kernels import ActuatedController

    assert ActuatedController(_Plain(), Actuation(4)).limits_inside is False
