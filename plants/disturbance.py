"""The disturbance ``d(t)`` of a plant, and the project's stateless noise generator.

A plant evaluates ``d`` at its integrator's stage times, so ``d`` is a pure
function of ``t`` (and of a key for noise): :func:`disturbance_into` writes
``d(t)`` (n,) from a :class:`DisturbanceParams`, the same kernel in every loop
and worker.  The kinds (:data:`KINDS`):

* ``none``: 0;
* ``paper``: ``amp₀ cos(freq₀ t)`` on every channel (the paper: 0.1, 0.5);
* ``constant``: ``level_i``;
* ``step``: ``level_i`` for ``t ≥ t_step``, 0 before;
* ``sinusoid``: ``amp_i sin(freq_i t + phase_i)``;
* ``noise``: band-limited Gaussian noise, below.

Noise without state: knot ``j`` of channel ``i`` is ``std_i · g(key, i, j)``
at ``t = j Δ`` (``Δ = 1 / (2 · bandwidth)``), ``d`` the linear
interpolation between the two knots around ``t``.  ``g`` is a standard
normal from two counter-based uniforms: ``splitmix64`` of ``key + 2c + 1`` and
``key + 2c + 2`` with the counter ``c = i·2⁴⁰ + j`` (wrapping, unsigned), 53 bits
each, by Box–Muller (``√(−2 ln u₁) cos(2π u₂)``).  So ``d(t)`` costs two
knots' hashes at any ``t``, in any order, with O(1) memory, and a run's noise
is a function of its key alone (not of the loop or the worker that runs it).
Linear interpolation of white knots: the spectrum falls as sinc² past the
bandwidth (first zero at ``2·bandwidth``), and the variance between knots
dips to half the knots' at the midpoints.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lbkan_fmu.jit import inline_kernel, kernel

NONE, PAPER, CONSTANT, STEP, SINUSOID, NOISE = 0, 1, 2, 3, 4, 5
KINDS = {"none": NONE, "paper": PAPER, "constant": CONSTANT, "step": STEP, "sinusoid": SINUSOID, "noise": NOISE}

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_CHANNEL = np.uint64(1 << 40)


class DisturbanceParams(NamedTuple):
    """``d(t)``'s numbers (n channels): ``kind`` (:data:`KINDS`), ``level`` (n,), ``t_step``, ``amp``,
    ``freq``, ``phase`` (n,), ``std`` (n,), ``spacing`` Δ (s) and ``key`` (uint64) of the noise."""

    kind: int
    level: np.ndarray
    t_step: float
    amp: np.ndarray
    freq: np.ndarray
    phase: np.ndarray
    std: np.ndarray
    spacing: float
    key: np.uint64


def disturbance_params(kind: str, n: int, level=0.0, t_step: float = 0.0, amp=0.0, freq=0.0, phase=0.0,
                       std=0.0, spacing: float = 1.0, key: int = 0) -> DisturbanceParams:
    """A :class:`DisturbanceParams` of ``kind`` with every vector broadcast to n channels (float64, C order).

    Every vector is a fresh writable array: ``ascontiguousarray`` of the
    read-only view ``broadcast_to`` gives an (n,) input returned that view, so
    a scenario's per-channel vectors came out read-only and a scalar's
    writable, and numba compiles a loop of its own for each mix of the two
    (five whole-loop compiles of the test suite differed in nothing else).
    """
    vec = lambda v: np.array(np.broadcast_to(np.asarray(v, dtype=float), (n,)), order="C")
    return DisturbanceParams(KINDS[kind], vec(level), float(t_step), vec(amp), vec(freq), vec(phase), vec(std),
                             float(spacing), np.uint64(key))


def paper(n: int, d_amp: float = 0.1, d_freq: float = 0.5) -> DisturbanceParams:
    """The paper's ``d_amp cos(d_freq t)`` on every channel."""
    return disturbance_params("paper", n, amp=d_amp, freq=d_freq)


@inline_kernel
def splitmix64(z):
    """The splitmix64 finaliser of the uint64 ``z + golden`` (Steele, Lea, Flood 2014)."""
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@inline_kernel
def gaussian(key, i, j):
    """The standard normal of channel ``i``, counter ``j`` (int) under ``key`` (uint64): Box–Muller."""
    c = np.uint64(i) * _CHANNEL + np.uint64(j)
    base = key + c + c
    h1 = splitmix64(base + np.uint64(1))
    h2 = splitmix64(base + np.uint64(2))
    u1 = (float(h1 >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)     # (0, 1]
    u2 = float(h2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)             # [0, 1)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@inline_kernel
def noise_into(dp, t, d):
    """``d_i = std_i`` × the knots ``g(key, i, j)``, ``g(key, i, j+1)`` interpolated at ``t`` (``j = ⌊t/Δ⌋``)."""
    s = t / dp.spacing
    fj = np.floor(s)
    w = s - fj
    j = np.int64(fj)
    for i in range(d.shape[0]):
        g0 = gaussian(dp.key, i, j)
        g1 = gaussian(dp.key, i, j + 1)
        d[i] = dp.std[i] * (g0 + (g1 - g0) * w)


@inline_kernel
def disturbance_into(dp, t, d):
    """``d = d(t)`` (n,) of ``dp`` (:class:`DisturbanceParams`)."""
    k = dp.kind
    if k == PAPER:
        v = dp.amp[0] * np.cos(dp.freq[0] * t)
        for i in range(d.shape[0]):
            d[i] = v
    elif k == CONSTANT:
        for i in range(d.shape[0]):
            d[i] = dp.level[i]
    elif k == STEP:
        on = t >= dp.t_step
        for i in range(d.shape[0]):
            d[i] = dp.level[i] if on else 0.0
    elif k == SINUSOID:
        for i in range(d.shape[0]):
            d[i] = dp.amp[i] * np.sin(dp.freq[i] * t + dp.phase[i])
    elif k == NOISE:
        noise_into(dp, t, d)
    else:
        for i in range(d.shape[0]):
            d[i] = 0.0


@kernel
def disturbance_at(dp, t, d):
    """:func:`disturbance_into` for a Python caller (the Recorder's ``d`` series, the FMU's injection)."""
    disturbance_into(dp, t, d)


@inline_kernel
def measured_into(key, sigma, k, x, out):
    """``out_i = x_i + sigma_i · g(key, i, k)``: what the controller sees at step ``k`` (white Gaussian
    measurement noise, a fresh normal per step and channel), (n,)."""
    for i in range(x.shape[0]):
        out[i] = x[i] + sigma[i] * gaussian(key, i, k)


@inline_kernel
def seen(key, sigma, k, x, xm):
    """What the controller sees at step ``k``: ``x`` itself without noise (``sigma`` of length 0), else
    :func:`measured_into` into ``xm`` (n,), which it returns; the record keeps the true ``x``."""
    if sigma.shape[0]:
        measured_into(key, sigma, k, x, xm)
        return xm
    return x


@inline_kernel
def inject_into(dp, binv, t, u, d, out):
    """``out = u + B⁻¹ d(t)`` (``binv`` (n_u, n)), ``d = d(t)``: an FMU's inputs with the disturbance."""
    disturbance_into(dp, t, d)
    for i in range(out.shape[0]):
        acc = 0.0
        for j in range(d.shape[0]):
            acc += binv[i, j] * d[j]
        out[i] = u[i] + acc


@kernel
def measured_at(key, sigma, k, x, out):
    """:func:`measured_into` for a Python caller (the generic loop)."""
    measured_into(key, sigma, k, x, out)


@kernel
def inject_at(dp, binv, t, u, d, out):
    """:func:`inject_into` for a Python caller (the generic loop)."""
    inject_into(dp, binv, t, u, d, out)
