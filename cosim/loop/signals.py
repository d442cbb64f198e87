"""The test-signal references (step, ramp, square, multisine, CSV file) as one compiled record and kernel.

A compiled loop takes every reference kind as one :class:`ReferenceParams`
(the kind an integer) and :func:`reference_into`; the
generic loop calls :class:`Signal`, which runs the very same kernel
(:func:`reference_at`), so the loops agree bit for bit.  The formulas are
those of :class:`cosim.config.reference.ReferenceConfig`'s docstring.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import inline_kernel

#: The kinds of :class:`ReferenceParams` (``SINUSOID``: :func:`sinusoid_into`).
SINUSOID, STEP, RAMP, SQUARE, MULTISINE, FILE = 0, 1, 2, 3, 4, 5
KIND_CODES = {"sinusoid": SINUSOID, "step": STEP, "ramp": RAMP, "square": SQUARE, "multisine": MULTISINE,
              "file": FILE}


class ReferenceParams(NamedTuple):
    """Any reference's numbers for a compiled loop.

    ``kind`` (:data:`KIND_CODES`); ``a``, ``b``, ``c`` (n,): the sinusoid's, a ramp's
    slopes (``a``), a square wave's amplitudes (``a``); ``offset``; ``start``,
    ``period``, ``duty`` (ramp, square); ``tt``, ``vv``, ``ww`` (rows, m): a
    step's times (padded with +inf) and levels (n, m); a multisine's
    frequencies, amplitudes and phases (1, m); a file's sample times (1, m),
    ``xd`` samples (n, m) and derivative columns (n, m) or (n, 0).
    """

    kind: int
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    offset: float
    start: float
    period: float
    duty: float
    tt: np.ndarray
    vv: np.ndarray
    ww: np.ndarray


def reference_params(kind: int, n: int, a=None, b=None, c=None, offset: float = 0.0, start: float = 0.0,
                     period: float = 1.0, duty: float = 0.5, tt=None, vv=None, ww=None) -> ReferenceParams:
    """A :class:`ReferenceParams` with every array of its type (float64, C order; empty where unused)."""
    vec = lambda v: np.zeros(n) if v is None else np.ascontiguousarray(v, dtype=float)
    tab = lambda v: np.zeros((1, 0)) if v is None else np.ascontiguousarray(np.atleast_2d(v), dtype=float)
    return ReferenceParams(int(kind), vec(a), vec(b), vec(c), float(offset), float(start), float(period),
                           float(duty), tab(tt), tab(vv), tab(ww))


@inline_kernel
def step_into(t, ref, xd, xd_dot):
    """``xd_i = offset + levels_i[j]`` for ``times_i[j] ≤ t < times_i[j+1]``, ``offset`` before; ``ẋd = 0``."""
    for i in range(xd.shape[0]):
        level = ref.offset
        for j in range(ref.tt.shape[1]):
            if not ref.tt[i, j] <= t:
                break
            level = ref.offset + ref.vv[i, j]
        xd[i] = level
        xd_dot[i] = 0.0


@inline_kernel
def ramp_into(t, ref, xd, xd_dot):
    """``xd = offset + a (t − start)``, ``ẋd = a`` from ``start`` on; ``offset``, 0 before."""
    on = t >= ref.start
    for i in range(xd.shape[0]):
        if on:
            xd[i] = ref.offset + ref.a[i] * (t - ref.start)
            xd_dot[i] = ref.a[i]
        else:
            xd[i] = ref.offset
            xd_dot[i] = 0.0


@inline_kernel
def square_into(t, ref, xd, xd_dot):
    """``offset ± a``: ``+`` over the first ``duty`` of each ``period`` from ``start``; ``offset`` before; ``ẋd = 0``."""
    sign = 0.0
    if t >= ref.start:
        s = t - ref.start
        ph = s - ref.period * math.floor(s / ref.period)
        sign = 1.0 if ph < ref.duty * ref.period else -1.0
    for i in range(xd.shape[0]):
        xd[i] = ref.offset + sign * ref.a[i]
        xd_dot[i] = 0.0


@inline_kernel
def multisine_into(t, ref, xd, xd_dot):
    """``xd = offset + Σ_j A_j sin(ω_j t + φ_j)``, ``ẋd = Σ_j A_j ω_j cos(ω_j t + φ_j)`` on every channel."""
    s = 0.0
    sd = 0.0
    for j in range(ref.tt.shape[1]):
        arg = ref.tt[0, j] * t + ref.ww[0, j]
        s += ref.vv[0, j] * np.sin(arg)
        sd += ref.vv[0, j] * ref.tt[0, j] * np.cos(arg)
    for i in range(xd.shape[0]):
        xd[i] = ref.offset + s
        xd_dot[i] = sd


@inline_kernel
def file_into(t, ref, xd, xd_dot):
    """Linear interpolation of the samples ``(tt[0], vv)``, held beyond the ends (``ẋd = 0`` there);
    ``ẋd`` the segment's slope, or the derivative columns ``ww`` interpolated when given."""
    ts = ref.tt[0]
    m = ts.shape[0]
    n = xd.shape[0]
    if m < 2 or t < ts[0] or t >= ts[m - 1]:
        last = 0 if (m < 2 or t < ts[0]) else m - 1
        for i in range(n):
            xd[i] = ref.offset + ref.vv[i, last]
            xd_dot[i] = 0.0
        return
    j = np.searchsorted(ts, t, side="right") - 1
    dt = ts[j + 1] - ts[j]
    w = (t - ts[j]) / dt
    given = ref.ww.shape[1] > 0
    for i in range(n):
        dv = ref.vv[i, j + 1] - ref.vv[i, j]
        xd[i] = ref.offset + (ref.vv[i, j] + dv * w)
        if given:
            xd_dot[i] = ref.ww[i, j] + (ref.ww[i, j + 1] - ref.ww[i, j]) * w
        else:
            xd_dot[i] = dv / dt


@inline_kernel
def sinusoid_into(t, ref, xd, xd_dot):
    """``xd = offset + a sin(b t + c)`` and ``ẋd = a b cos(b t + c)`` of ``ref``
    (:class:`cosim.loop.reference.SinusoidParams` or a :class:`ReferenceParams`)."""
    sn = cs = arg = np.nan
    for i in range(xd.shape[0]):
        a = ref.b[i] * t + ref.c[i]
        # The paper draws one (a, b, c) for every component: the sine and cosine once, not n times.
        if not a == arg:
            arg = a
            sn, cs = np.sin(arg), np.cos(arg)
        xd[i] = ref.a[i] * sn + ref.offset
        xd_dot[i] = ref.a[i] * ref.b[i] * cs


@inline_kernel
def reference_into(t, ref, xd, xd_dot):
    """Any reference (a :class:`ReferenceParams`) at ``t`` into ``xd``, ``xd_dot`` (n,).

    The sinusoid first, :func:`sinusoid_into` itself (the paper's kind: one comparison before it).
    """
    if ref.kind == SINUSOID:
        sinusoid_into(t, ref, xd, xd_dot)
    elif ref.kind == STEP:
        step_into(t, ref, xd, xd_dot)
    elif ref.kind == RAMP:
        ramp_into(t, ref, xd, xd_dot)
    elif ref.kind == SQUARE:
        square_into(t, ref, xd, xd_dot)
    elif ref.kind == MULTISINE:
        multisine_into(t, ref, xd, xd_dot)
    else:
        file_into(t, ref, xd, xd_dot)


@inline_kernel
def signal_accel_into(t, ref, xdd):
    """``ẍd`` (n,) of the test signals into ``xdd`` (the second-order plants' ``q̈d``).

    Ramp 0; multisine ``−Σ_j A_j ω_j² sin(ω_j t + φ_j)``; a file with derivative columns the slope of
    its interpolated ``ẋd`` (0 beyond the ends); step and square 0 (refused with ``order = 2``).
    """
    n = xdd.shape[0]
    for i in range(n):
        xdd[i] = 0.0
    if ref.kind == MULTISINE:
        s = 0.0
        for j in range(ref.tt.shape[1]):
            w = ref.tt[0, j]
            s -= ref.vv[0, j] * w * w * np.sin(w * t + ref.ww[0, j])
        for i in range(n):
            xdd[i] = s
    elif ref.kind == FILE and ref.ww.shape[1] > 0:
        ts = ref.tt[0]
        m = ts.shape[0]
        if m >= 2 and ts[0] <= t < ts[m - 1]:
            j = np.searchsorted(ts, t, side="right") - 1
            dt = ts[j + 1] - ts[j]
            for i in range(n):
                xdd[i] = (ref.ww[i, j + 1] - ref.ww[i, j]) / dt


def signal_params(cfg, n: int, names: tuple[str, ...] = ()) -> ReferenceParams:
    """The :class:`ReferenceParams` of a test-signal ``[reference]`` (``cfg``, checked) for n channels."""
    kind = KIND_CODES[cfg.kind]
    if kind == STEP:
        sched = cfg.step_schedule(n)
        m = max(len(ts) for ts, _ in sched)
        tt, vv = np.full((n, m), np.inf), np.zeros((n, m))
        for i, (ts, ls) in enumerate(sched):
            tt[i, :len(ts)], vv[i, :len(ls)] = ts, ls
        return reference_params(kind, n, offset=cfg.offset, tt=tt, vv=vv)
    if kind == RAMP:
        return reference_params(kind, n, a=cfg.per_channel("slopes", n), offset=cfg.offset, start=cfg.start)
    if kind == SQUARE:
        return reference_params(kind, n, a=cfg.per_channel("square_amplitude", n), offset=cfg.offset,
                                start=cfg.start, period=cfg.period, duty=cfg.duty)
    if kind == MULTISINE:
        return reference_params(kind, n, offset=cfg.offset, tt=cfg.frequencies, vv=cfg.amplitudes, ww=cfg.phases)
    from cosim.config.reference_file import read_reference

    t, xd, xd_dot = read_reference(cfg.file, n, names)
    return reference_params(kind, n, offset=cfg.offset, tt=t, vv=xd,
                            ww=np.zeros((n, 0)) if xd_dot is None else xd_dot)
