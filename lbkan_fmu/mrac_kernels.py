"""The compiled step of MRAC (issue 26: to be written by its owner).

Placeholder signatures only, so that :mod:`lbkan_fmu.control_step` compiles; they refuse to run.
"""

from __future__ import annotations

from lbkan_fmu.jit import step_kernel


@step_kernel
def mrac_step(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi):
    raise ValueError("the MRAC kernel is not built yet")


@step_kernel
def mrac_step_actuated(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, act, u, clipped, counts):
    raise ValueError("the MRAC kernel is not built yet")
