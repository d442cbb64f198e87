"""One control step of any controller a compiled loop runs: the network kinds, the linear rivals, MRAC.

The compiled loops (the fused built-in loop, the compiled FMU loop) call :func:`control_step` (or
:func:`control_step_actuated` when the plant has an input map or limits) with the arrays of a
controller's :class:`lbkan_fmu.lyapunov.KernelState`; the integer ``kind`` picks the kernel:

- a network kind (:mod:`lbkan_fmu.networks.kinds`): the Lyapunov-based step
  (:func:`lbkan_fmu.lyapunov.lb_step`);
- ``KIND_LINEAR``: the state-space law every linear rival takes (:mod:`lbkan_fmu.linear.form`,
  kernel in :mod:`lbkan_fmu.linear.kernels`);
- ``KIND_MRAC``: model-reference adaptive control (:mod:`lbkan_fmu.mrac_kernels`);
- ``KIND_ORDER2 + k`` for a network kind ``k``: the second-order filtered-error law
  (:func:`lbkan_fmu.filtered_error.lb2_step`), last so that the first-order steps meet one more
  comparison only.

The arguments are :func:`~lbkan_fmu.lyapunov.lb_step`'s for every kind, so a loop is written once;
each kernel documents what it keeps in ``theta``, ``state``, ``ip``, ``fp`` and ``work``.

Both are inlined into the loop (numba IR): the loop then calls the kind's kernel itself, as it called
:func:`~lbkan_fmu.lyapunov.lb_step` before the rivals, instead of forwarding the sixteen arguments
(numba passes an array as its fields) through a call of its own.  With the fused loop's one call
site each, a fused Lb-KAN step went from 14,974 to 14,895 instructions (callgrind, 3000 steps
minus 1000 of ``execute``; the tree before the rivals: 14,661).
"""

from __future__ import annotations

from lbkan_fmu.jit import inline_kernel
from lbkan_fmu.linear.kernels import linear_step, linear_step_actuated
from lbkan_fmu.filtered_error import lb2_step, lb2_step_actuated
from lbkan_fmu.lyapunov import lb_step, lb_step_actuated
from lbkan_fmu.mrac_kernels import mrac_step, mrac_step_actuated
from lbkan_fmu.networks.kinds import KIND_LINEAR, KIND_MRAC, KIND_ORDER2


@inline_kernel
def control_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges):
    """One sample of the controller ``kind``; ``u``, ``e``, ``phi`` out, ``theta``/``state`` updated.

    Arguments as :func:`lbkan_fmu.lyapunov.lb_step`.  Returns ``‖θ̂_{k+1}‖`` (0 without parameters).
    """
    if kind == KIND_LINEAR:
        return linear_step(x, xd, xd_dot, state, ip, fp, work, e, u, phi)
    if kind == KIND_MRAC:
        return mrac_step(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi)
    if kind >= KIND_ORDER2:
        return lb2_step(kind - KIND_ORDER2, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi,
                        ranges)
    return lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges)


@inline_kernel
def control_step_actuated(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, ranges, act, u,
                          clipped, counts):
    """:func:`control_step` with the input map and limits inside the step.

    Arguments as :func:`lbkan_fmu.lyapunov.lb_step_actuated`: ``v`` the law's output, ``u`` the
    input to apply; each kernel applies its own anti-windup rule to the clipped channels.
    """
    if kind == KIND_LINEAR:
        return linear_step_actuated(x, xd, xd_dot, state, ip, fp, work, e, v, phi, act, u, clipped, counts)
    if kind == KIND_MRAC:
        return mrac_step_actuated(x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, act, u,
                                  clipped, counts)
    if kind >= KIND_ORDER2:
        return lb2_step_actuated(kind - KIND_ORDER2, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v,
                                 phi, ranges, act, u, clipped, counts)
    return lb_step_actuated(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, v, phi, ranges, act, u,
                            clipped, counts)
