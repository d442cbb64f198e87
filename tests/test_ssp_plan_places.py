"""A system's compiled loop compiles once for every component count up to a power of two.

numba types a tuple with its length, so :class:`plants.ssp.system_kernels.SystemKernelPlan` pads its
component tuples to :func:`~plants.ssp.system_kernels.places` (m) and steps only the first ``m``: the
plans of a 2- and a 3-component system have one numba type (one compile of the loop, about 90 s, not
two). That the padded loop gives the generic master's numbers bit for bit is
``tests/test_ssp_compiled.py``'s (2 components) and ``tests/test_ssp_instances.py``'s (3).
"""

from __future__ import annotations

import numba
import pytest

from plants.ssp.system import SSPPlant
from plants.ssp.system_kernels import MIN_PLACES, places
from tests.ssp_text import system_folder
from tests.test_ssp_instances import N, gains


@pytest.mark.parametrize("m, expected", [(1, 4), (2, 4), (3, 4), (4, 4), (5, 8), (8, 8), (9, 16)])
def test_places_are_a_power_of_two_at_least_the_minimum(m, expected):
    assert MIN_PLACES == 4 and places(m) == expected


def plan_of(ssd, inputs, states):
    with SSPPlant(ssd, inputs, states) as plant:
        plant.reset(None)
        return plant.kernel_plan().plan


def test_two_and_three_components_give_one_numba_type(fmu_dir, tmp_path):
    two = plan_of(system_folder(tmp_path, fmu_dir), [f"actuator.u{i}" for i in N], [f"plant.x{i}" for i in N])
    three = plan_of(gains(tmp_path, fmu_dir, False), [f"act1.u{i}" for i in N], [f"plant.x{i}" for i in N])
    assert (two.m, three.m) == (2, 3)
    assert len(two.parts) == len(three.parts) == len(two.reads) == len(three.reads) == 4
    assert two.parts[2] is two.parts[3] is two.parts[1]         # padded with the last component's plan
    assert numba.typeof(two) == numba.typeof(three)
