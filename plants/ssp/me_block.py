"""The model-exchange components of an SSP system, integrated together by the project's one RK4.

The state vector is every component's continuous states, one after the
other; a stage evaluation at ``(t, xs)`` sets every component's time and
states, then in Gauss–Seidel order gathers each one's inputs (from the
controller's ``u`` and the value store: the co-simulation values held, the
model-exchange outputs of this stage) and reads its outputs into the store,
and last asks each for its derivatives.  The step is
:func:`plants.rk4.rk4_python` (the arithmetic of every plant of the project),
``n_substeps`` per communication step at ``ts = t + i·hs``.

Events are not handled across components: a component with event indicators
or time events is refused at its first reset (one line).
"""

from __future__ import annotations

import math
from ctypes import c_double

import numpy as np

from lbkan_fmu.errors import ConfigError
from plants import rk4


class MEBlock:
    """The model-exchange components of one system (``parts`` FMUPlants of kind ``"me"``, in coupling order).

    Parameters
    ----------
    parts : list of FMUPlant
    gathers : list of callables
        ``gather(u, store) -> u_c`` per part.
    slots : list of (ndarray, ndarray)
        Store slots of each part's states and extras.
    store : ndarray
        The system's value store (shared, written in place).
    n_substeps : int
    n_u : int
        The number of the controller's inputs.
    """

    def __init__(self, parts, gathers, slots, store, n_substeps: int, n_u: int):
        self.parts, self.gathers, self.slots, self.store = parts, gathers, slots, store
        self.n_sub = int(n_substeps)
        self.n_u = n_u
        self.rk4_step = rk4.rk4_python(self._stage)

    def start(self, t0: float) -> None:
        """After the parts' reset: refuse events, lay out the state vector, evaluate the outputs at ``t0``."""
        self.solvers = [p.solver for p in self.parts]
        sizes = []
        for p, me in zip(self.parts, self.solvers):
            if me.nz or me.next_event < math.inf:
                raise ConfigError(f"SSP plant: model-exchange component {p.path.name} has events (event indicators "
                                  "or time events); events across the components of a system are not supported")
            sizes.append(me.nx)
        self.cuts = np.cumsum([0, *sizes])
        n = int(self.cuts[-1])
        self.v = {k: np.zeros(n) for k in ("x", "xs", "k1", "k2", "k3", "k4")}
        self.c = [((c_double * m)(), (c_double * m)()) for m in sizes]      # per part: states in, derivatives out
        self.views = [tuple(np.ctypeslib.as_array(a) for a in pair) if m else (np.zeros(0), np.zeros(0))
                      for pair, m in zip(self.c, sizes)]
        for j, me in enumerate(self.solvers):
            self.v["x"][self.cuts[j]:self.cuts[j + 1]] = me.v["x"]
        self.u = np.zeros(self.n_u)      # the controller's inputs are 0 until its first step
        self._evaluate(t0, self.v["x"], None)

    def _evaluate(self, t: float, xs: np.ndarray, k: np.ndarray | None) -> None:
        """Set time and states, inputs and outputs in order, then the derivatives into ``k`` (None: skip)."""
        cuts, store = self.cuts, self.store
        for j, me in enumerate(self.solvers):
            me.check(me.ops.set_time(t), "set_time", t)
            if me.nx:
                self.views[j][0][:] = xs[cuts[j]:cuts[j + 1]]
                me.check(me.ops.set_states(self.c[j][0], me.nx), "set_states", t)
        for j, part in enumerate(self.parts):
            ports = part.ports
            if len(self.gathers[j].u_c):
                ports.apply_u(t, self.gathers[j](self.u, store))
            st, ex = self.slots[j]
            if len(st):
                store[st] = ports.read_states(t)
            if len(ex):
                store[ex] = ports.observed(t)[0]
        if k is None:
            return
        for j, me in enumerate(self.solvers):
            if me.nx:
                me.check(me.ops.get_derivatives(self.c[j][1], me.nx), "get_derivatives", t)
                k[cuts[j]:cuts[j + 1]] = self.views[j][1]

    def _stage(self, _ctx, j, t, xs, k):
        self._evaluate(t, xs, k)

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Integrate every part from ``t`` to ``t + h`` (``u`` held); the store ends with the outputs at ``t + h``."""
        self.u = u
        v = self.v
        x, xs, k1, k2, k3, k4 = v["x"], v["xs"], v["k1"], v["k2"], v["k3"], v["k4"]
        hs = h / self.n_sub
        for i in range(self.n_sub):
            ts = t + i * hs         # from the index, never accumulated
            self._evaluate(ts, x, k1)
            self.rk4_step(None, ts, hs, x, xs, k1, k2, k3, k4)
        te = t + h
        self._evaluate(te, x, None)
        for part, me in zip(self.parts, self.solvers):
            s, _enter, terminate = me.ops.completed_integrator_step()
            me.check(s, "completed_integrator_step", te)
            if terminate:
                part.terminated(te, f"{me.names['completed_integrator_step']} asked to terminate at t={te:g}")
