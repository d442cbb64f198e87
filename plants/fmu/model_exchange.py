"""The fixed-step solver that advances a model-exchange FMU for :class:`plants.fmu.plant.FMUPlant`.

Classical RK4 (or forward Euler), ``n_substeps`` solver steps per
communication step, stage times ``ts + hs/2``, ``ts + hs`` with
``ts = t + s*hs`` from the substep index (never accumulated) and ``u`` held —
the step of :mod:`plants.rk4`, which the built-in plant and the compiled loop share.

Events (docs/method.md §5): a time event (``nextEventTime``) inside a solver step is
stepped to — the solver step ends there, the event is handled and the rest
of the step follows.  After each solver step the event indicators are read;
a sign change is located by bisection in time, re-integrating from the
solver step's start with one shorter step, until the bracket is no wider than
``event_tolerance``; the state is put at the bracket's end (just past the
crossing, where the FMU's own event test holds), the event handled (FMI 2.0
``fmi2NewDiscreteStates`` loop, FMI 3.0 ``fmi3UpdateDiscreteStates``, then
continuous-time mode) and the rest of the step integrated.  ``event_times``
lists every located state event.
"""

from __future__ import annotations

import math
from ctypes import c_double

import numpy as np

from plants.fmu import binding as fmi
from plants import rk4

_MAX_EVENT_ITERATIONS = 1000


class ModelExchange:
    """The fixed-step solver of a model-exchange FMU for one run (built by :meth:`FMUPlant.reset`).

    Holds the continuous state vector ``x`` (shape (nx,), the FMU's order) in
    ctypes arrays with numpy views; the stage arithmetic is :func:`plants.rk4.rk4_python`'s, in place.
    """

    def __init__(self, plant, b, t0: float):     # plant: the FMUPlant it advances (plant.py imports this module)
        spec = plant.spec
        self.plant, self.ops = plant, b.me_ops()
        self.names = {op: b.name(op) for op in fmi.MEOps._fields}
        self.nx, self.nz = nx, nz = spec.n_continuous, spec.n_event_indicators
        self._c = {k: (c_double * nx)() for k in ("x", "xs", "xs0", "k1", "k2", "k3", "k4")}
        self._zc = {k: (c_double * max(nz, 1))() for k in ("z", "zn")}
        self.v = {k: np.ctypeslib.as_array(a) for k, a in self._c.items()}
        self.z, self.zn = (np.ctypeslib.as_array(a)[:nz] for a in self._zc.values())
        self.y = np.empty(len(spec.states))
        # States that are not continuous states (outputs of them) are read from the FMU after a step.
        self.idx = None if spec.state_index is None else np.array(spec.state_index, dtype=np.intp)
        self.next_event = math.inf
        self.tolerance = plant.event_tolerance
        self.event_times: list[float] = []
        self.step = self._make_step(plant.integrator, plant.n_substeps)
        self.event_iteration(t0)    # exitInitializationMode leaves the FMU in event mode

    def check(self, s: int, op: str, t: float) -> None:
        """The plant's status policy on a non-OK status ``s`` of the call ``op`` at ``t``."""
        if s:
            self.plant.on_status(s, self.names[op], t)

    def outputs(self) -> np.ndarray:
        if self.idx is None:
            return self.plant.ports.read_states(math.nan)
        np.take(self.v["x"], self.idx, out=self.y)
        return self.y

    def refresh(self, t: float = math.nan) -> None:
        """Re-read x and the event indicators from the FMU (after an event, or a restored FMU state)."""
        self.check(self.ops.get_states(self._c["x"], self.nx), "get_states", t)
        if self.nz:
            self.check(self.ops.get_event_indicators(self._zc["z"], self.nz), "get_event_indicators", t)

    def _make_step(self, integrator: str, n_sub: int):
        ops, nx, on_status = self.ops, self.nx, self.plant.on_status
        set_time, set_states, get_der = ops.set_time, ops.set_states, ops.get_derivatives
        n_time, n_states, n_der = (self.names[k] for k in ("set_time", "set_states", "get_derivatives"))
        c, v = self._c, self.v
        x_c, xs_c, k1_c, k2_c, k3_c, k4_c = (c[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
        x, xs, k1, k2, k3, k4 = (v[k] for k in ("x", "xs", "k1", "k2", "k3", "k4"))
        euler_update = rk4.euler_update.py_func
        y, idx, take = self.y, self.idx, np.take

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
            euler_update(x, hs, k1)

        stage_k = (None, k2_c, k3_c, k4_c)

        def stage(_ctx, j, t, _xs, _k):
            rhs(t, xs_c, stage_k[j])

        rk4_step = rk4.rk4_python(stage)

        def rk4_substep(ts, hs):
            rhs(ts, x_c, k1_c)
            rk4_step(None, ts, hs, x, xs, k1, k2, k3, k4)

        substep = rk4_substep if integrator == "rk4" else euler
        self.substep = substep      # for the compiled loop, which hands it a step with an event
        apply_u, advance, outputs = self.plant.ports.apply_u, self.advance, self.outputs

        def step(t, h, u):
            apply_u(t, u)
            hs = h / n_sub
            for i in range(n_sub):
                ts = t + i * hs         # from the index, never accumulated
                advance(substep, ts, hs)
            if idx is None:
                return outputs()
            take(x, idx, out=y)
            return y

        return step

    def advance(self, substep, ts: float, hs: float) -> None:
        """One solver step ``[ts, ts + hs]``, cut at time events and located state events."""
        ops, check, x, xa = self.ops, self.check, self.v["x"], self.v["xs0"]
        te = ts + hs
        slack = 1e-9 * hs
        a = ts
        while True:
            b = self.next_event if self.next_event < te - slack else te
            if self.nz:
                xa[:] = x
            # an uncut step takes hs itself: (ts + hs) - ts need not equal hs
            substep(a, hs if a == ts and b == te else b - a)
            check(ops.set_time(b), "set_time", b)
            check(ops.set_states(self._c["x"], self.nx), "set_states", b)
            event = False
            if self.nz:
                check(ops.get_event_indicators(self._zc["zn"], self.nz), "get_event_indicators", b)
                if np.any((self.z > 0) != (self.zn > 0)):
                    b = self._locate(substep, a, b, xa)
                    self.event_times.append(b)
                    event = True
            s, enter, terminate = ops.completed_integrator_step()
            check(s, "completed_integrator_step", b)
            if terminate:
                self.plant.terminated(b, f"{self.names['completed_integrator_step']} asked to terminate at t={b:g}")
            if event or enter or b + slack >= self.next_event:
                check(ops.enter_event_mode(), "enter_event_mode", b)
                self.event_iteration(b)
            else:
                self.z[:] = self.zn
            if b >= te - slack:
                return
            a = b

    def _locate(self, substep, a: float, b: float, xa: np.ndarray) -> float:
        """Bisect ``(a, b]`` for the first sign change of an indicator; leave x and the FMU at the end."""
        ops, check, x, z = self.ops, self.check, self.v["x"], self.z
        lo, hi = a, b
        x_hi = x.copy()
        while hi - lo > self.tolerance:
            mid = lo + (hi - lo) / 2
            if not lo < mid < hi:       # the bracket is one ulp wide
                break
            x[:] = xa
            substep(a, mid - a)
            check(ops.set_time(mid), "set_time", mid)
            check(ops.set_states(self._c["x"], self.nx), "set_states", mid)
            check(ops.get_event_indicators(self._zc["zn"], self.nz), "get_event_indicators", mid)
            if np.any((z > 0) != (self.zn > 0)):
                hi, x_hi = mid, x.copy()
            else:
                lo = mid
        x[:] = x_hi
        check(ops.set_time(hi), "set_time", hi)
        check(ops.set_states(self._c["x"], self.nx), "set_states", hi)
        return hi

    def event_iteration(self, t: float) -> None:
        """Event mode at ``t``: new discrete states until no more, back to continuous time, re-read x."""
        ops, check = self.ops, self.check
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
