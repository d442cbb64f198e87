"""A block of FMU search candidates in one process: ``C`` instances of the FMU, one compiled block loop.

:func:`block_costs` resets every instance (``fmi2Reset``/``fmi3Reset`` and a
new initialisation, as :func:`cosim.studies.fmu_search.candidate_cost` does
per candidate), gathers their C addresses and runs
:func:`cosim.loop.fmu_search_lanes.kan_fmu_block_costs`; then, per lane, it
logs the Warnings the kernel noted and hands a status that stopped the lane
to that instance's status policy (:meth:`plants.fmu.status.StatusPolicy.kernel_status`),
so the instance is left as the single-candidate loop leaves it (a failed
one is instantiated again by the next reset) and the candidate's ``J`` is
``inf`` as there.  :func:`batch_unfit` says when the candidates must go one
at a time instead (the single-candidate loop covers every case).
"""

from __future__ import annotations

import numpy as np

from cosim.loop.fmu_search_lanes import FMULanes, FMUSearchLoop, kan_fmu_block_costs
from lbkan_fmu.actuation_kernels import ActuatedController
from lbkan_fmu.controller import LyapunovController
from lbkan_fmu.errors import PlantTerminated, RunError
from lbkan_fmu.networks.base import KIND_KAN
from plants.fmu.plant import FMUPlant
from plants.fmu.step_kernels import R_CALL, R_FROM_STEP, R_NWARN, R_STATUS, R_T

#: Warnings kept per lane and block (all are counted; the rest are summed up in one line).
LANE_WARNINGS = 16


def batch_unfit(plant, controller) -> str:
    """Why the search scenario's candidates go one at a time (``""``: they can go in blocks)."""
    if not isinstance(plant, FMUPlant):
        return "an SSP system (the blocks' lanes are instances of one FMU)"
    if plant.kind != "cs":
        return "model exchange (the solver's events are handled per instance in Python)"
    if why := plant.compiled_unfit():
        return why
    if plant.model_description.coSimulation.canBeInstantiatedOnlyOncePerProcess:
        return "the FMU can be instantiated only once per process"
    if not isinstance(controller, LyapunovController) or isinstance(controller, ActuatedController):
        return "an input map or actuator limits"
    if controller.network.kind != KIND_KAN:
        return f"{controller.name}: blocks are compiled for Lb-KAN only"
    return ""


def block_costs(plants, controller, reference, x0, thetas: np.ndarray, t0: float, h: float,
                n_steps: int) -> np.ndarray:
    """``J`` (C,) of the rows of ``thetas`` (C, p), row ``c`` on ``plants[c]`` (at least C instances).

    ``x0`` the search scenario's x(0) (None: the FMU's own start values);
    ``controller`` and ``reference`` the search scenario's (their network,
    gains and reference parameters; the controller's own state is not used).
    """
    C = thetas.shape[0]
    plants = plants[:C]
    x0s = [plant.reset(x0) for plant in plants]
    cfs = [plant.kernel_plan() for plant in plants]
    plan, n = cfs[0].plan, len(x0s[0])
    lanes = FMULanes(plan, np.array([cf.plan.c for cf in cfs], np.int64), np.stack([cf.plan.fn for cf in cfs]),
                     np.array([cf.plan.last_addr for cf in cfs], np.int64), np.zeros((C, LANE_WARNINGS, 2)),
                     np.zeros((C, 8), np.int64), np.zeros((C, 4)), np.empty(n), np.empty(n),
                     np.empty(len(plants[0].input_names)))
    net = controller.network
    ip, fp = net.packed()
    loop = FMUSearchLoop(np.array(x0s[0], dtype=float), float(t0), float(h), int(n_steps), reference.params(),
                         ip, fp, controller.gains.array())
    costs = kan_fmu_block_costs(np.ascontiguousarray(thetas.T, dtype=float), loop, lanes)
    for c, (plant, cf) in enumerate(zip(plants, cfs)):
        _lane_reports(plant, cf.names, lanes.warn[c], lanes.irep[c], lanes.frep[c])
    return costs


def _lane_reports(plant, names, warn, irep, frep) -> None:
    """One lane's Warnings logged as the single loop logs them, and the status that stopped it applied."""
    kept = min(int(irep[R_NWARN]), warn.shape[0])
    plant.kernel_warnings(names, warn, kept)
    if irep[R_NWARN] > kept:
        plant.warn(f"{int(irep[R_NWARN]) - kept} more Warnings in this search block")
    if irep[R_STATUS]:
        try:
            plant.kernel_status(names, irep[R_STATUS], irep[R_CALL], frep[R_T], irep[R_FROM_STEP])
        except (RunError, PlantTerminated):     # the candidate's J is inf; the instance is ended
            pass
