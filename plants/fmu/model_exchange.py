"""The fixed-step solver that advances a model-exchange FMU for :class:`plants.fmu.plant.FMUPlant`.

Classical RK4 (or forward Euler), ``n_substeps`` solver steps per
communication step, stage times ``ts + hs/2``, ``ts + hs`` with
``ts = t + s*hs`` from the substep index (never accumulated) and ``u`` held —
the arithmetic of :func:`plants.four_state.advance`.  Events are handled at
the end of each solver step (see :mod:`plants.fmu.plant`).
"""

from __future__ import annotations

import math
from ctypes import c_double

import numpy as np

from plants.fmu import binding as fmi

_MAX_EVENT_ITERATIONS = 1000


class ModelExchange:
    """The fixed-step solver of a model-exchange FMU for one run (built by :meth:`FMUPlant.reset`).

    Holds the continuous state vector ``x`` (shape (nx,), the FMU's order) in
    ctypes arrays with numpy views; the stage arithmetic runs in place with
    ``out=`` ufuncs, as :func:`plants.four_state.advance` spells it.
    """

    def __init__(self, plant: FMUPlant, b, t0: float):
        spec = plant._spec
        self.plant, self.ops = plant, b.me_ops()
        self.names = {op: b.name(op) for op in fmi.MEOps._fields}
        self.nx, self.nz = nx, nz = spec.n_continuous, spec.n_event_indicators
        self._c = {k: (c_double * nx)() for k in ("x", "xs", "k1", "k2", "k3", "k4")}
        self._zc = {k: (c_double * max(nz, 1))() for k in ("z", "zn")}
        self.v = {k: np.ctypeslib.as_array(a) for k, a in self._c.items()}
        self.z, self.zn = (np.ctypeslib.as_array(a)[:nz] for a in self._zc.values())
        self.y = np.empty(len(spec.states))
        self.idx = np.array(spec.state_index, dtype=np.intp)
        self.next_event = math.inf
        self.time_event_logged = False
        self.set_u = b.real_setter(plant._vr_u, len(plant._u), plant._u_c)
        self.set_name = b.name("set_real")
        self.step = self._make_step(plant.integrator, plant.n_substeps)
        self.event_iteration(t0)    # exitInitializationMode leaves the FMU in event mode

    def _check(self, s: int, op: str, t: float) -> None:
        if s:
            self.plant._on_status(s, self.names[op], t)

    def outputs(self) -> np.ndarray:
        np.take(self.v["x"], self.idx, out=self.y)
        return self.y

    def refresh(self, t: float = math.nan) -> None:
        """Re-read x and the event indicators from the FMU (after an event, or a restored FMU state)."""
        self._check(self.ops.get_states(self._c["x"], self.nx), "get_states", t)
        if self.nz:
            self._check(self.ops.get_event_indicators(self._zc["z"], self.nz), "get_event_indicators", t)

    def _make_step(self, integrator: str, n_sub: int):
        ops, nx, on_status = self.ops, self.nx, self.plant._on_status
        set_time, set_states, get_der = ops.set_time, ops.set_states, ops.get_derivatives
        n_time, n_states, n_der = (self.names[k] for k in ("set_time", "set_states", "get_derivatives"))
        c, v = self._c, self.v
        x_c, xs_c, k1_c, k2_c, k3_c, k4_c = (c[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
        x, xs, k1, k2, k3, k4 = (v[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
        tmp, acc = np.empty(nx), np.empty(nx)
        mul, add = np.multiply, np.add
        u_view, set_u, set_name = self.plant._u, self.set_u, self.set_name
        after, y, idx, take = self._after_substep, self.y, self.idx, np.take

        def rhs(t, state_c, k_c):
            s = set_time(t)
            if s:
                on_status(s, n_time, t)
            s = set_states(state_c, nx)
            if s:
                on_status(s, n_states, t)
            s = get_der(k_c, nx)
            if s:
                on_status(s, n_der, t)

        def euler(ts, hs):
            rhs(ts, x_c, k1_c)
            mul(k1, hs, out=tmp)
            add(x, tmp, out=x)

        def rk4(ts, hs):
            half = hs / 2
            rhs(ts, x_c, k1_c)
            add(x, mul(k1, half, out=tmp), out=xs)
            rhs(ts + half, xs_c, k2_c)
            add(x, mul(k2, half, out=tmp), out=xs)
            rhs(ts + half, xs_c, k3_c)
            add(x, mul(k3, hs, out=tmp), out=xs)
            rhs(ts + hs, xs_c, k4_c)
            add(k1, mul(k2, 2.0, out=acc), out=acc)         # ((k1 + 2 k2) + 2 k3) + k4, then * hs/6
            add(acc, mul(k3, 2.0, out=tmp), out=acc)
            add(acc, k4, out=acc)
            add(x, mul(acc, hs / 6, out=acc), out=x)

        substep = rk4 if integrator == "rk4" else euler

        def step(t, h, u):
            u_view[:] = u
            s = set_u()
            if s:
                on_status(s, set_name, t)
            hs = h / n_sub
            for i in range(n_sub):
                ts = t + i * hs         # from the index, never accumulated
                substep(ts, hs)
                after(ts, ts + hs)
            take(x, idx, out=y)
            return y

        return step

    def _after_substep(self, ts: float, te: float) -> None:
        """Accept the solver step at ``te``: completedIntegratorStep, then time/state events."""
        ops, plant, check = self.ops, self.plant, self._check
        check(ops.set_time(te), "set_time", te)
        check(ops.set_states(self._c["x"], self.nx), "set_states", te)
        s, enter, terminate = ops.completed_integrator_step()
        check(s, "completed_integrator_step", te)
        if terminate:
            plant.terminated(te, f"{self.names['completed_integrator_step']} asked to terminate at t={te:g}")
        event = bool(enter)
        slack = 1e-9 * (te - ts)
        if te + slack >= self.next_event:
            if self.next_event < te - slack and not self.time_event_logged:
                self.time_event_logged = True
                plant._warn(f"time event at t={self.next_event:g} falls inside the solver step [{ts:g}, {te:g}]; "
                            "the fixed-step solver handles it at the end of the step (logged once)")
            event = True
        if self.nz:
            check(ops.get_event_indicators(self._zc["zn"], self.nz), "get_event_indicators", te)
            crossed = np.flatnonzero((self.z > 0) != (self.zn > 0))
            self.z[:] = self.zn
            if crossed.size:
                plant.unlocated_state_events += int(crossed.size)
                plant._warn(f"state event (event indicator {', '.join(map(str, crossed))} changed sign) in "
                            f"[{ts:g}, {te:g}] cannot be located by the fixed-step solver; handled at t={te:g}")
                event = True
        if event:
            check(ops.enter_event_mode(), "enter_event_mode", te)
            self.event_iteration(te)

    def event_iteration(self, t: float) -> None:
        """Event mode at ``t``: new discrete states until no more, back to continuous time, re-read x."""
        ops, check = self.ops, self._check
        for _ in range(_MAX_EVENT_ITERATIONS):
            s, again, terminate, _x_changed, defined, next_time = ops.new_discrete_states()
            check(s, "new_discrete_states", t)
            if terminate:
                self.plant.terminated(t, f"{self.names['new_discrete_states']} asked to terminate at t={t:g}")
            if not again:
                break
        else:
            self.plant.abort(f"event iteration at t={t:g} did not converge after {_MAX_EVENT_ITERATIONS} "
                             f"{self.names['new_discrete_states']} calls")
        check(ops.enter_continuous_time_mode(), "enter_continuous_time_mode", t)
        self.next_event = float(next_time) if defined else math.inf
        self.refresh(t)
