"""An SSP system of FMUs as one :class:`plants.Plant`.

Each component is an :class:`plants.fmu.plant.FMUPlant` (its archive,
description checks, binding, status policy and recording rules: nothing of
FMI is written twice here), built with the inputs the system feeds it and
the outputs it reads.  A *value store* holds every output read (one float
slot each, :mod:`plants.ssp.wiring`); a component's inputs are gathered from
the controller's ``u`` and from the store (``factor·v + offset``) before it
moves.

The master (docs/guide/ssp.md):

* ``coupling = "gauss-seidel"`` — the co-simulation components step
  ``t -> t + h`` one after the other in the order of :mod:`plants.ssp.order`,
  each with the values its predecessors just produced; then the
  model-exchange components, together;
* ``coupling = "jacobi"`` — every component steps with the values of ``t``
  (the store as it was when the step began).

Model-exchange components are integrated together by one RK4
(:mod:`plants.ssp.me_block`), the connections between them evaluated at
every stage; what they get from co-simulation components (and give them) is
held over the step.

A second or later component sharing an FMU that can be instantiated only once
per process runs in a process of its own (:mod:`plants.ssp.instance_process`,
co-simulation only); the master calls it as any other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from lbkan_fmu.errors import ConfigError
from plants.fmu.archive import ArchiveLimits
from plants.fmu.options import FMUPlantOptions
from plants.fmu.plant import FMUPlant
from plants.ssp.instance_process import InstanceProcess
from plants.ssp.system_kernels import SystemKernelPlans
from plants.ssp.me_block import MEBlock
from plants.ssp.ssd import read_ssp
from plants.ssp.wiring import wire

COUPLINGS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class SSPOptions:
    """How an :class:`SSPPlant` runs.

    Attributes
    ----------
    coupling : {"gauss-seidel", "jacobi"}
    override : sequence of str
        Driven inputs whose connection is cut (``component.variable``).
    no_feedthrough : sequence of str
        Outputs declared free of direct feed-through (breaks a false loop).
    observe : sequence of str
        Further Real outputs recorded (``component.variable``).
    start_values : mapping
        ``component.variable -> value``, applied after the SSD's parameter bindings.
    integrator, n_substeps
        The model-exchange components' solver (``"rk4"`` only) and its steps per communication step.
    t0 : float
    limits : ArchiveLimits
    """

    coupling: str = "gauss-seidel"
    override: Sequence[str] = ()
    no_feedthrough: Sequence[str] = ()
    observe: Sequence[str] = ()
    start_values: Mapping[str, object] = field(default_factory=dict)
    integrator: str = "rk4"
    n_substeps: int = 1
    t0: float = 0.0
    limits: ArchiveLimits = ArchiveLimits()


class _Gather:
    """``u_c`` of one component from the controller's ``u`` and a store (precomputed index arrays)."""

    def __init__(self, feeds, n):
        self.u_c = np.zeros(n)
        pick = lambda tag: [j for j, f in enumerate(feeds) if f[0] == tag]
        self.u_pos = np.array(pick("u"), np.intp)
        self.u_src = np.array([feeds[j][1] for j in self.u_pos], np.intp)
        self.v_pos = np.array(pick("v"), np.intp)
        self.v_src = np.array([feeds[j][1] for j in self.v_pos], np.intp)
        self.fac = np.array([feeds[j][2] for j in self.v_pos])
        self.off = np.array([feeds[j][3] for j in self.v_pos])
        # most connections are plain copies: no arithmetic, the value itself (bit for bit)
        self.plain = bool(np.all(self.fac == 1.0) and np.all(self.off == 0.0))

    def __call__(self, u, store):
        out = self.u_c
        out[self.u_pos] = u[self.u_src]
        if self.plain:
            out[self.v_pos] = store[self.v_src]
        else:
            out[self.v_pos] = store[self.v_src] * self.fac + self.off
        return out


class SSPPlant(SystemKernelPlans):
    """An SSP system (``.ssp`` zip or ``.ssd`` in its folder) as a plant.

    Parameters
    ----------
    path : path-like
        The ``.ssp`` or ``.ssd`` file.
    inputs : sequence of str, length m
        ``component.variable`` inputs (or system input connectors) receiving ``u``.
    states : sequence of str, length n
        Real outputs read as ``x`` (their start values receive ``x0``).
    drift : sequence of str, length n, optional
        Outputs holding the true drift ``f(x)``.
    options : SSPOptions

    Attributes
    ----------
    input_names, output_names, drift_names : tuple of str
    components : tuple of str
        The components' dotted names, in SSD order.
    order : tuple of str
        The Gauss–Seidel order of the co-simulation components.
    coupling : str
    """

    def __init__(self, path, inputs: Sequence[str], states: Sequence[str], drift: Sequence[str] | None = None,
                 options: SSPOptions = SSPOptions()):
        self.path = Path(path)
        self._parts: list[FMUPlant] = []
        self._closed = False
        self._stepper = self._not_ready
        if options.coupling not in COUPLINGS:
            raise ConfigError(f"SSP plant {self.path}: coupling must be \"gauss-seidel\" or \"jacobi\", got "
                              f"{options.coupling!r}")
        if options.integrator != "rk4":
            raise ConfigError(f"SSP plant {self.path}: its model-exchange components are integrated by RK4; "
                              f"integrator {options.integrator!r} is not supported")
        self.structure = s = read_ssp(self.path, options.limits)
        try:
            self._build(s, tuple(inputs), tuple(states), tuple(drift or ()), options)
        except BaseException:
            self.close()
            raise

    def _build(self, s, inputs, states, drift, o: SSPOptions) -> None:
        if drift and len(drift) != len(states):
            raise ConfigError(f"SSP plant {self.path}: {len(drift)} drift values for {len(states)} states")
        w = wire(s, inputs, states, drift, o)
        self.input_names, self.output_names, self.drift_names = inputs, states, drift
        self.observe_names = tuple(o.observe)
        self.coupling, self.t0 = o.coupling, float(o.t0)
        self.components = tuple(p.name for p in w.ports)
        for p in w.ports:
            opts = FMUPlantOptions(kind=p.kind, start_values=p.parameters, limits=o.limits, t0=o.t0,
                                   observe=tuple(p.extras), integrator="rk4", n_substeps=o.n_substeps)
            make = partial(InstanceProcess, p.name) if p.own_process else FMUPlant      # a process of its own
            self._parts.append(make(s.component(p.name).fmu, p.inputs, p.states, None, opts))
        self._wiring = w
        self._store = np.zeros(w.n_slots)
        self._old = np.zeros(w.n_slots)
        self._gather = [_Gather(p.feeds, len(p.inputs)) for p in w.ports]
        self._slots = [(np.array(p.slots[:len(p.states)], np.intp), np.array(p.slots[len(p.states):], np.intp))
                       for p in w.ports]
        self._cs = [i for i in w.order if w.ports[i].kind == "cs"]
        self._me = [i for i in w.order if w.ports[i].kind == "me"]
        self.order = tuple(w.ports[i].name for i in self._cs)
        self._x_idx = np.array(w.state_slots, np.intp)
        self._f_idx = np.array(w.drift_slots, np.intp)
        self._obs_idx = np.array(w.observe_slots, np.intp)
        # where each component's states sit in x (x0 is handed out by these)
        self._x_pos = [np.array([w.state_slots.index(p.slots[j]) for j in range(len(p.states))], np.intp)
                       for p in w.ports]
        self.x0_default = "fmu" if any(part.x0_default == "fmu" for part in self._parts) else "draw"
        self._block = MEBlock([self._parts[i] for i in self._me], [self._gather[i] for i in self._me],
                              [self._slots[i] for i in self._me], self._store, o.n_substeps, len(inputs)) if self._me else None
        self._y = np.empty(len(states))

    # ------------------------------------------------------------ the plant contract

    def _take(self, i: int, y, t: float) -> None:
        """Component ``i``'s outputs into the store: its states (``y``) and extras (observed)."""
        st, ex = self._slots[i]
        self._store[st] = y
        if len(ex):
            self._store[ex] = self._parts[i].observed(t)[0]

    def reset(self, x0=None) -> np.ndarray:
        """Initialise every component (``x0``, shape (n,), to the states' start values); return the outputs."""
        if self._closed:
            raise RuntimeError(f"SSPPlant {self.path.name}: reset() after close()")
        self._stepper = self._not_ready
        x0 = None if x0 is None else np.array(x0, dtype=float).reshape(-1)
        if x0 is not None and x0.shape != (len(self.output_names),):
            raise ConfigError(f"SSP plant {self.path}: x0 must be {len(self.output_names)} numbers for "
                              f"{', '.join(self.output_names)}, got {x0.tolist()}")
        for i, part in enumerate(self._parts):
            sub = None if x0 is None or not len(self._x_pos[i]) else x0[self._x_pos[i]]
            self._take(i, part.reset(sub), self.t0)
        if self._block is not None:
            self._block.start(self.t0)
        self._stepper = self._make_step()
        return np.array(self._store[self._x_idx], copy=True)

    def step(self, t: float, h: float, u: np.ndarray) -> np.ndarray:
        """Advance every component from ``t`` to ``t + h`` with ``u`` held; the outputs (a reused array)."""
        return self._stepper(t, h, u)

    def _not_ready(self, t, h, u):
        what = "after close()" if self._closed else "before reset()"
        raise RuntimeError(f"SSPPlant {self.path.name}: step() {what}")

    def _make_step(self):
        """The step for this coupling, its per-component calls bound once (the closed loop's hot path)."""
        store, old, x_idx, y, block = self._store, self._old, self._x_idx, self._y, self._block
        jacobi = self.coupling == "jacobi"
        src = old if jacobi else store
        calls = [(self._parts[i].step, self._gather[i], *self._slots[i],
                  self._parts[i].observed if len(self._slots[i][1]) else None) for i in self._cs]

        def step(t, h, u):
            if jacobi:
                old[:] = store
                if block is not None:       # sees every value of t: before any co-simulation step
                    block.step(t, h, u)
            th = t + h
            for part_step, gather, st, ex, observed in calls:
                store[st] = part_step(t, h, gather(u, src))
                if observed is not None:
                    store[ex] = observed(th)[0]
            if not jacobi and block is not None:
                block.step(t, h, u)
            store.take(x_idx, out=y)
            return y
        return step

    @property
    def has_drift(self) -> bool:
        """``[plant] drift`` names outputs (else :meth:`drift` is None and the metrics have no rms_f)."""
        return bool(self.drift_names)

    def drift(self, y=None) -> np.ndarray | None:
        """The drift outputs now (shape (n,), a new array), or None when none were named."""
        if not self.drift_names:
            return None
        return np.array(self._store[self._f_idx], copy=True)

    @property
    def observe_groups(self):
        """One group: the ``observe`` outputs (float64)."""
        return [(np.dtype(float), self.observe_names)] if self.observe_names else []

    def observed(self, t: float) -> list[np.ndarray]:
        return [self._store[self._obs_idx]] if self.observe_names else []

    @property
    def event_times(self) -> list[float]:
        return sorted(e for p in self._parts for e in p.event_times)

    def close(self) -> None:
        """Close every component and remove the ``.ssp`` extraction; idempotent (the event times are kept)."""
        already, self._closed = self._closed, True
        self._stepper = self._not_ready
        structure = None if already else getattr(self, "structure", None)
        try:
            for part in self._parts:
                part.close()        # idempotent itself
        finally:
            if structure is not None:
                structure.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
