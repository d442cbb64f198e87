"""The compiled step of :class:`lbkan_fmu.linear.form.LinearLaw` (its docstring is the step).

:func:`linear_step` and :func:`linear_step_actuated` have the fixed signatures that
:mod:`lbkan_fmu.control_step` dispatches to (``KIND_LINEAR``); they read the law from the arrays
:func:`lbkan_fmu.linear.form.pack` makes:

``ip`` (int64): ``[n, nz, N, schedule_index, model, anti_windup, use_G, integrator_channel (nz)]``
with ``model`` 1 for ``feedforward = "model"``, ``anti_windup`` one of :data:`AW_NONE`,
:data:`AW_FREEZE`, :data:`AW_BACK`, ``use_G`` 0 when ``G`` is the identity (skipped).

``fp`` (float64), row-major, in this order: ``D`` (N, n, n), ``A`` (nz, nz), ``B`` (nz, n),
``C`` (n, nz), ``K_aw`` (nz, n), ``A_f`` (N, n, n), ``b0`` (N, n), ``G`` (n, n), ``s_grid`` (N).

``state``: the controller state ``z`` (nz,).  ``work`` (:func:`work_size`): ``[0, n)`` the model's
``ẋd − f_lin(xd)``, ``[n, 2n)`` the feedforward, ``[2n, 3n)`` ``v_sat``, ``[3n, 3n + nz)`` the new
``z``, then ``n (n + 1)`` for solving ``B⁻¹ v_sat = u − o`` (a full input matrix).

No parameters are adapted: both return 0.0 (‖θ̂‖ of an empty θ̂).
"""

from __future__ import annotations

from lbkan_fmu.actuation import MAP_DIAG, MAP_FULL
from lbkan_fmu.actuation_kernels import actuate
from lbkan_fmu.jit import inline_kernel, step_kernel

#: ``ip[5]``: the anti-windup rule (:data:`lbkan_fmu.linear.form.ANTI_WINDUPS` in that order of codes).
AW_NONE, AW_FREEZE, AW_BACK = 0, 1, 2
#: Header length of ``ip`` before ``integrator_channel``.
IP_HEAD = 7


def work_size(n: int, nz: int) -> int:
    """Floats of ``work`` for ``n`` states and ``nz`` controller states (module docstring)."""
    return 3 * n + nz + n * (n + 1)


@inline_kernel
def _offsets(n, nz, N):
    """Start of ``D, A, B, C, K_aw, A_f, b0, G, s_grid`` in ``fp``."""
    o_d = 0
    o_a = o_d + N * n * n
    o_b = o_a + nz * nz
    o_c = o_b + nz * n
    o_k = o_c + n * nz
    o_af = o_k + nz * n
    o_b0 = o_af + N * n * n
    o_g = o_b0 + N * n
    o_s = o_g + n * n
    return o_d, o_a, o_b, o_c, o_k, o_af, o_b0, o_g, o_s


@inline_kernel
def _locate(fp, o_s, N, s):
    """``(j, w)``: the schedule interval and weight of ``s`` (held at the ends: ``w = 0``)."""
    if N == 1 or s <= fp[o_s]:
        return 0, 0.0
    if s >= fp[o_s + N - 1]:
        return N - 1, 0.0
    j = 0
    while fp[o_s + j + 1] <= s:
        j += 1
    return j, (s - fp[o_s + j]) / (fp[o_s + j + 1] - fp[o_s + j])


@inline_kernel
def _at(fp, off, size, j, w, idx):
    """Entry ``idx`` of a scheduled block (``size`` floats per point) at ``(j, w)``."""
    a = fp[off + j * size + idx]
    if w == 0.0:
        return a
    return (1.0 - w) * a + w * fp[off + (j + 1) * size + idx]


@inline_kernel
def _law(x, xd, xd_dot, state, ip, fp, work, e, v, phi):
    """Steps 1–3 of the law: ``e``, ``Φ̂`` and ``v``."""
    n, nz, N = ip[0], ip[1], ip[2]
    o_d, o_a, o_b, o_c, o_k, o_af, o_b0, o_g, o_s = _offsets(n, nz, N)
    for i in range(n):
        e[i] = x[i] - xd[i]
    j, w = _locate(fp, o_s, N, xd[ip[3]])
    if ip[4]:
        for i in range(n):
            fx = 0.0
            fxd = 0.0
            for k in range(n):
                a = _at(fp, o_af, n * n, j, w, i * n + k)
                fx += a * x[k]
                fxd += a * xd[k]
            b0 = _at(fp, o_b0, n, j, w, i)
            phi[i] = fx + b0
            work[i] = xd_dot[i] - (fxd + b0)
        for i in range(n):
            if ip[6]:
                s = 0.0
                for k in range(n):
                    s += fp[o_g + i * n + k] * work[k]
                work[n + i] = s
            else:
                work[n + i] = work[i]
    else:
        for i in range(n):
            phi[i] = 0.0
            work[n + i] = xd_dot[i]
    for i in range(n):
        de = 0.0
        for k in range(n):
            de += _at(fp, o_d, n * n, j, w, i * n + k) * e[k]
        cz = 0.0
        for r in range(nz):
            cz += fp[o_c + i * nz + r] * state[r]
        v[i] = work[n + i] - (de + cz)


@inline_kernel
def _next_z(state, ip, fp, work, e):
    """``work[3n:3n+nz] = A z + B e`` (step 5 before anti-windup)."""
    n, nz, N = ip[0], ip[1], ip[2]
    o_d, o_a, o_b, o_c, o_k, o_af, o_b0, o_g, o_s = _offsets(n, nz, N)
    for r in range(nz):
        s = 0.0
        for l in range(nz):
            s += fp[o_a + r * nz + l] * state[l]
        for k in range(n):
            s += fp[o_b + r * n + k] * e[k]
        work[3 * n + r] = s


@step_kernel
def linear_step(x, xd, xd_dot, state, ip, fp, work, e, u, phi):
    """One sample of the law without limits: ``u = v``, so ``v_sat = v`` and nothing freezes.

    ``x``, ``xd``, ``xd_dot`` (n,) in; ``e``, ``u``, ``phi`` (n,) out; ``state`` (the law's ``z``)
    advanced; ``ip``, ``fp``, ``work`` as in the module docstring.  Returns 0.0.
    """
    _law(x, xd, xd_dot, state, ip, fp, work, e, u, phi)
    nz = ip[1]
    if nz:
        n = ip[0]
        _next_z(state, ip, fp, work, e)
        for r in range(nz):
            state[r] = work[3 * n + r]
    return 0.0


@inline_kernel
def _solve(work, base, n):
    """Solve the ``n × n`` system stored at ``work[base:]`` (row-major) with its right-hand side after it,
    by Gaussian elimination with partial pivoting; the solution replaces the right-hand side."""
    rhs = base + n * n
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(work[base + r * n + c]) > abs(work[base + p * n + c]):
                p = r
        if p != c:
            for k in range(n):
                t = work[base + c * n + k]
                work[base + c * n + k] = work[base + p * n + k]
                work[base + p * n + k] = t
            t = work[rhs + c]
            work[rhs + c] = work[rhs + p]
            work[rhs + p] = t
        for r in range(c + 1, n):
            f = work[base + r * n + c] / work[base + c * n + c]
            for k in range(c, n):
                work[base + r * n + k] -= f * work[base + c * n + k]
            work[rhs + r] -= f * work[rhs + c]
    for c in range(n - 1, -1, -1):
        s = work[rhs + c]
        for k in range(c + 1, n):
            s -= work[base + c * n + k] * work[rhs + k]
        work[rhs + c] = s / work[base + c * n + c]


@step_kernel
def linear_step_actuated(x, xd, xd_dot, state, ip, fp, work, e, v, phi, act, u, clipped, counts):
    """:func:`linear_step` with the input map and limits ``act`` inside, and the law's anti-windup.

    ``v`` (n,) out: the law's output; ``u`` the input to apply, ``clipped``, ``counts`` as for
    :func:`lbkan_fmu.actuation_kernels.actuate`.  ``v_sat`` is ``v`` unless a channel was
    clipped, else the clipped ``u`` mapped back (``(u − o) / s`` per channel, or the solution of
    ``B⁻¹ v_sat = u − o`` for a full ``B``).  The law's ``anti_windup`` decides (``act.freeze``,
    the networks' rule, is not read).  Returns 0.0.
    """
    _law(x, xd, xd_dot, state, ip, fp, work, e, v, phi)
    c = actuate(act, v, u, clipped, counts)
    n, nz, N = ip[0], ip[1], ip[2]
    if nz == 0:
        return 0.0
    _next_z(state, ip, fp, work, e)
    if c:
        aw = ip[5]
        if aw == AW_BACK:
            o_d, o_a, o_b, o_c, o_k, o_af, o_b0, o_g, o_s = _offsets(n, nz, N)
            if act.mode == MAP_FULL:
                base = 3 * n + nz
                for i in range(n):
                    for k in range(n):
                        work[base + i * n + k] = act.binv[i, k]
                    work[base + n * n + i] = u[i] - act.offset[i]
                _solve(work, base, n)
                for i in range(n):
                    work[2 * n + i] = work[base + n * n + i]
            elif act.mode == MAP_DIAG:
                for i in range(n):
                    work[2 * n + i] = (u[i] - act.offset[i]) / act.scale[i]
            else:
                for i in range(n):
                    work[2 * n + i] = u[i]
            for r in range(nz):
                s = 0.0
                for k in range(n):
                    s += fp[o_k + r * n + k] * (work[2 * n + k] - v[k])
                work[3 * n + r] += s
        elif aw == AW_FREEZE:
            full = act.mode == MAP_FULL
            for r in range(nz):
                ch = ip[IP_HEAD + r]
                if ch >= 0 and (full or clipped[ch]):
                    work[3 * n + r] = state[r]
    for r in range(nz):
        state[r] = work[3 * n + r]
    return 0.0
