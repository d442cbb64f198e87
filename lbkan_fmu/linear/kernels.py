"""The compiled step of :class:`lbkan_fmu.linear.form.LinearLaw` (issue 26: to be written by its owner).

Placeholder signatures only, so that :mod:`lbkan_fmu.control_step` compiles; they refuse to run.
"""

from __future__ import annotations

from lbkan_fmu.jit import step_kernel


@step_kernel
def linear_step(x, xd, xd_dot, state, ip, fp, work, e, u, phi):
    raise ValueError("the linear kernel is not built yet")


@step_kernel
def linear_step_actuated(x, xd, xd_dot, state, ip, fp, work, e, v, phi, act, u, clipped, counts):
    raise ValueError("the linear kernel is not built yet")
