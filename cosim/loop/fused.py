"""Compiled fast path: the master loop fused with the built-in plant and a Lyapunov controller.

Same algorithm and order of operations as :func:`cosim.loop.master.simulate` with a
:class:`plants.FourStatePlant`, a :class:`lbkan_fmu.controller.LyapunovController`,
a :class:`cosim.loop.reference.Sinusoid` and a :class:`cosim.loop.observers.Recorder` —
the kernels are the very functions those objects call — but with no Python
between steps.  ``tests/test_fastpath.py`` checks that both give the same
numbers.  :func:`try_fused` runs it when the objects allow and returns
``None`` otherwise, so the caller falls back to the generic master.
"""

from __future__ import annotations

import numpy as np
from lbkan_fmu.jit import inline_kernel, kernel

from cosim.loop.master import FAILED, TRUNCATED, Outcome
from cosim.loop.observers import E2, E2_SS, F2, F2_SS, N_SS, THETA_MAX, Recorder
from cosim.loop.reference import Sinusoid
from lbkan_fmu.controller import LyapunovController
from lbkan_fmu.lyapunov import lb_step
from plants.four_state import INTEGRATORS, FourStatePlant, advance, drift


@inline_kernel
def sinusoid_into(t, a, b, c, offset, xd, xd_dot):
    """``xd = offset + a sin(b t + c)`` and ``ẋd = a b cos(b t + c)`` (:class:`cosim.loop.reference.Sinusoid`)."""
    for i in range(xd.shape[0]):
        arg = b[i] * t + c[i]
        xd[i] = a[i] * np.sin(arg) + offset
        xd_dot[i] = a[i] * b[i] * np.cos(arg)


@kernel
def fused_loop(kind, theta, state, ip, fp, work, g, gains, phi, x, t0, h, n_steps, ra, rb, rc, roff,
               d_amp, d_freq, integrator, n_sub, every, k_ss,
               rec_t, rec_x, rec_xd, rec_u, rec_e, rec_f, rec_phi, rec_tn, acc,
               ranges, snap_every, snap_t, snap_theta, snap_ranges):
    """Run up to ``n_steps``; return ``(steps completed, 0 if finite else 1)``.

    Arguments are the arrays of the objects :func:`try_fused` takes apart;
    ``x``, ``theta``, ``state``, the ``rec_*`` arrays and ``acc`` are updated
    in place.
    """
    n = x.shape[0]
    e = np.empty(n)
    u = np.empty(n)
    f = np.empty(n)
    xd = np.empty(n)
    xd_dot = np.empty(n)
    pw = np.zeros((5, 4))
    for k in range(n_steps):
        t = t0 + k * h
        sinusoid_into(t, ra, rb, rc, roff, xd, xd_dot)
        tn = lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, h, u, phi, ranges)
        drift(x, f)
        e2 = 0.0
        f2 = 0.0
        usum = 0.0
        for i in range(n):
            e2 += e[i] * e[i]
            r = f[i] - phi[i]
            f2 += r * r
            usum += u[i]
        acc[E2] += e2
        acc[F2] += f2
        if k >= k_ss:
            acc[E2_SS] += e2
            acc[F2_SS] += f2
            acc[N_SS] += 1
        if tn > acc[THETA_MAX]:
            acc[THETA_MAX] = tn
        if k % snap_every == 0 or k == n_steps - 1:
            s = k // snap_every if k % snap_every == 0 else snap_t.shape[0] - 1
            snap_t[s] = t
            snap_theta[s, :] = theta
            snap_ranges[s, :, :] = ranges
        if k % every == 0:
            r = k // every
            rec_t[r] = t
            rec_tn[r] = tn
            for i in range(n):
                rec_x[r, i] = x[i]
                rec_xd[r, i] = xd[i]
                rec_u[r, i] = u[i]
                rec_e[r, i] = e[i]
                rec_f[r, i] = f[i]
                rec_phi[r, i] = phi[i]
        if not np.isfinite(usum):
            return k, 1
        advance(t, h, x, u, d_amp, d_freq, integrator, n_sub, pw)
        s = 0.0
        for i in range(n):
            s += x[i]
        if not np.isfinite(s):
            return k + 1, 1
    return n_steps, 0


def try_fused(plant, controller, reference, t0: float, h: float, n_steps: int, observers, x0=None):
    """Run the fused loop if the objects are the built-in kinds; else return ``None``.

    Resets the plant and the controller like :func:`cosim.loop.master.simulate`
    and leaves them in the state the generic loop would (``θ̂``, ``x``).
    """
    if not (type(plant) is FourStatePlant and isinstance(controller, LyapunovController)
            and isinstance(reference, Sinusoid) and len(observers) == 1 and type(observers[0]) is Recorder
            and observers[0].has_drift):
        return None
    rec = observers[0]
    x = plant.reset(x0)
    controller.reset()
    kind, theta, state, ip, fp, work, g, gains, phi, ranges = controller.kernel_arrays()
    steps, diverged = fused_loop(
        kind, theta, state, ip, fp, work, g, gains, phi, x, float(t0), float(h), int(n_steps),
        reference.a, reference.b, reference.c, float(reference.offset),
        plant.d_amp, plant.d_freq, INTEGRATORS[plant.integrator], plant.n_substeps, rec.every, rec.k_steady,
        rec.t, rec.x, rec.xd, rec.u, rec.e, rec.f, rec.phi_hat, rec.theta_norm, rec.acc,
        ranges, rec.snapshot_every, rec.snap_t, rec.snap_theta, rec.snap_ranges)
    plant.set_x(x)
    controller.sync_after_kernel()
    t_end = t0 + steps * h
    if diverged:
        outcome = Outcome(steps, t_end, FAILED, f"non-finite state or input at t={t_end:g}")
    else:
        outcome = Outcome(steps, t_end, TRUNCATED)
    rec.finish(outcome.steps, outcome.status)
    return outcome
