"""The composition root of a run: plant, controller, reference and recorder from (scenario, seed).

Random draws come from the seed through independent ``numpy.random.Generator``
streams, ``SeedSequence(seed).spawn(3)`` → (initial state, reference,
controller initialisation), so that for a given seed ``x(0)`` and the
trajectory are the same whatever the controller (whose draw count differs)
and a run is reproducible from (scenario, seed) alone.

The controller is built by its kind's role (:mod:`lbkan_fmu.registry`: one builder per role in
:data:`BUILDERS`, the network of a Lyapunov-based kind from the registry's ``network``), so no
kind is named here.  :mod:`cosim.run.runner` executes what this module builds and writes it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from cosim.config import scenario as sc
from cosim.config.disturbance import channels as disturbance_channels
from cosim.config.plant import one_or
from cosim.errors import ConfigError
from cosim.loop.observers import Recorder
from cosim.loop.recording import RecordingPlan
from cosim.loop.reference import Signal, Sinusoid, reference_for
from cosim.loop.step_response import tracker_for
from cosim.run.build_mechanical import build_mechanical
from cosim.run.companions import companions
from cosim.run.plant_setup import build_plant, initial_state
from cosim.run.signal_setup import disturbance_for, injection_for, measurement_for, signal_keys
from cosim.storage.init_files import load_init
from lbkan_fmu import registry

_log = logging.getLogger(__name__)


@dataclass
class RunSetup:
    """The objects of one run and the draws that made them."""

    plant: object
    controller: object
    reference: Sinusoid | Signal
    x0: np.ndarray | None
    x0_source: str = "given"    # "given", "drawn" or "fmu" (the plant's own: x0 None)
    disturbance: object = None  # plants.disturbance.DisturbanceParams: d(t) of the run (recorded as d)
    inject: object = None       # cosim.loop.noise.Injection: an FMU's u + B⁻¹ d, or None
    measure: object = None      # cosim.loop.noise.Measurement: the controller's x + σ w_k, or None


def streams(seed: int):
    """The three generators of a run: ``(plant, reference, controller)``."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]


def _network_kind(kind: str, error: str) -> registry.ControllerKind:
    k = registry.get(kind)
    if k is None or k.role != registry.NETWORK:
        raise ConfigError(error)
    return k


def build_network(scenario: sc.Scenario, kind: str):
    """The network description of the Lyapunov-based controller ``kind`` and its config table."""
    k = _network_kind(kind, f"unknown controller {kind!r}; valid: {', '.join(registry.names())}")
    cfg = getattr(scenario.controller, kind)
    return k.network(cfg, *_network_ends(scenario)), cfg


def _network_ends(scenario: sc.Scenario) -> tuple[int, int]:
    """``(input width, output width)`` of the scenario's networks: (n, n), or (len(ζ), n) for order 2."""
    p = scenario.plant
    return scenario.controller.zeta_width(p.n_q, p.order), p.n_q


def architecture(scenario: sc.Scenario, kind: str) -> dict:
    """The scenario's network ``kind`` as a JSON-ready dict (what an initialisation file must match)."""
    k = _network_kind(kind, f"controller {kind!r} has no parameters to initialise; "
                            f"valid: {', '.join(registry.networks())}")
    return k.architecture(getattr(scenario.controller, kind), *_network_ends(scenario))


def load_init_for(path, scenario: sc.Scenario, kind: str) -> np.ndarray:
    """``θ̂(0)`` from the initialisation file ``path``, checked against the scenario's network ``kind``."""
    arch = architecture(scenario, kind)
    return load_init(path, kind, arch, build_network(scenario, kind)[0].num_params)


def build_controller(scenario: sc.Scenario, rng: np.random.Generator, kind: str | None = None,
                     theta0=None, plant=None):
    """The controller ``kind`` (default ``[controller] kind``) as the scenario configures it.

    ``θ̂(0)``: ``theta0`` if given, else the network's ``init`` file, else a
    draw from ``rng`` (the controller's own stream: x(0) and the reference
    are the same either way).  ``plant`` is needed only by an LQR without a
    model in the scenario: it is linearised from the model the plant provides.
    """
    kind = kind or scenario.controller.kind
    k = registry.get(kind)
    build = BUILDERS[k.role if k is not None else registry.NETWORK]   # unknown: the network's error
    return build(scenario, kind, rng, theta0, plant)


def _build_lyapunov(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    from lbkan_fmu.controller import LawGains, LyapunovController

    c = scenario.controller
    net, cfg = build_network(scenario, kind)
    if theta0 is None and cfg.init:
        theta0 = load_init(cfg.init, kind, architecture(scenario, kind), net.num_params)
    if theta0 is None:
        theta0 = net.init_params(rng, c.init_low, c.init_high)
    theta0 = _into_ball(theta0, c.theta_bar, cfg.init or f"U({c.init_low:g}, {c.init_high:g})^{net.num_params}")
    gains = LawGains(k_e=c.k_e, k_s=c.k_s, gamma=cfg.gamma, theta_bar=c.theta_bar, adapt=c.adapt)
    second = None
    if scenario.plant.order == 2:
        from lbkan_fmu.controller import SecondOrderLaw

        second = SecondOrderLaw(c.alpha_values(scenario.plant.n_q), scenario.controller.zeta_width(1, 2))
    return LyapunovController(net, scenario.run.step, theta0, gains, name=kind, second_order=second)


def _build_fmu(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    from cosim.run.controller_fmu import FMUController

    return FMUController(scenario.controller.fmu, scenario.run.step, scenario.run.t0)


def _build_constant(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    from lbkan_fmu.constant import ConstantInput

    c = scenario.controller
    n_u = len(plant.input_names) if plant is not None else scenario.plant.n
    u = c.u_const if len(c.u_const) != 1 else c.u_const * n_u
    if u and len(u) != n_u:
        raise ConfigError(f"{scenario.source}: controller.u_const: expected {one_or(n_u)} (one per plant "
                          f"input: {', '.join(plant.input_names) if plant else n_u}), got {len(u)}")
    return ConstantInput(scenario.plant.n, u or [0.0] * n_u)


def _build_linear(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    """A linear rival (:func:`cosim.run.build_rivals.build_rival`) or the LQR, with its margins."""
    from cosim.run.build_rivals import build_rival, lqr_margins

    ctrl = build_rival(scenario, kind, plant)
    if ctrl is None:
        ctrl = _build_lqr(scenario, kind, plant)
        lqr_margins(ctrl)
    return ctrl


def _build_lqr(scenario: sc.Scenario, kind: str, plant):
    from lbkan_fmu import linear

    q = getattr(scenario.controller, kind)
    n = scenario.plant.n
    Q, R = np.array(q.q), np.array(q.r)
    x_op = np.array(q.x_op) if q.x_op else None
    common = dict(design=q.design, feedforward=q.feedforward, x_op=x_op)
    h = scenario.run.step
    if q.a:
        return linear.lqr_for_model(np.array(q.a), np.array(q.b), h, Q if Q.size > 1 else Q[0],
                                    R if R.size > 1 else R[0], **common)
    Q = Q if Q.size == n else Q[0]
    R = R if R.size == n else R[0]
    act = scenario.plant.actuation()
    if not act.identity:        # designed on the plant as seen in v, like every controller's output
        from lbkan_fmu.actuation_kernels import InputMappedPlant

        plant = InputMappedPlant(plant, act)
    return linear.lqr_for_plant(plant, h, Q, R, **common)


def _build_mrac(scenario: sc.Scenario, kind: str, rng, theta0, plant):
    from lbkan_fmu import mrac

    m, n = getattr(scenario.controller, kind), scenario.plant.n
    try:
        law = mrac.design(n, m.am, m.bm, m.q, m.b, m.rate, m.gammas, m.theta_bar, m.regressor)
    except ConfigError as exc:      # "mrac: am must be ..." → the file and the key
        raise ConfigError(f"{scenario.source}: controller.{kind}.{str(exc).removeprefix('mrac: ')}") from None
    return mrac.MRACController(law, scenario.run.step, theta0, scenario.run.steady_from, name=kind)


#: The builder of each role of :mod:`lbkan_fmu.registry`: ``(scenario, kind, rng, theta0, plant)``.
BUILDERS = {registry.NETWORK: _build_lyapunov, registry.LINEAR: _build_linear,
            registry.CONSTANT: _build_constant, registry.FMU: _build_fmu, registry.ADAPTIVE: _build_mrac,
            registry.MECHANICAL: build_mechanical}

_said: set = set()


def _into_ball(theta0, theta_bar: float, origin: str) -> np.ndarray:
    """:func:`lbkan_fmu.controller.into_ball`, said once per ``origin`` (the file or the draw)."""
    from lbkan_fmu.controller import into_ball

    theta0, norm = into_ball(theta0, theta_bar)
    if norm is not None and origin not in _said:
        _said.add(origin)
        _log.warning("θ̂(0) from %s has norm %.4g > theta_bar %g: projected onto the ball (scaled by %.4g)",
                     origin, norm, theta_bar, theta_bar / norm)
    return theta0


def setup(scenario: sc.Scenario, seed: int, kind: str | None = None, log_file=None) -> RunSetup:
    """The plant, controller (behind the input map when there is one), reference and x(0) of a run."""
    plant_rng, ref_rng, ctrl_rng = streams(seed)
    n = scenario.plant.n
    p = scenario.plant
    dist_key, noise_key = signal_keys(seed)     # streams spawned after the three above: nothing else moves
    dist = disturbance_for(scenario, disturbance_channels(p)[0], dist_key)      # order-2 FMU: one per input
    plant = build_plant(p, scenario.run.t0, log_file, scenario.source, disturbance=dist)
    try:
        n_q = p.n_q         # the channels tracked: the positions of an order-2 plant
        reference = reference_for(scenario.reference, n_q, ref_rng, tuple(plant.output_names)[:n_q], p.order)
        inject, measure = injection_for(scenario, plant, dist), measurement_for(scenario, noise_key, n)
    except BaseException:
        plant.close()
        raise
    try:
        x0, x0_source = initial_state(p, plant, plant_rng)
        controller = build_controller(scenario, ctrl_rng, kind, plant=plant)
        act = p.actuation()
        if not act.identity:
            from lbkan_fmu.actuation_kernels import ActuatedController

            controller = ActuatedController(controller, act)
    except BaseException:
        plant.close()
        raise
    return RunSetup(plant, controller, reference, x0, x0_source, dist, inject, measure)


def close_controller(ctrl) -> None:
    """Free an FMU controller's instance, also behind the input map (ActuatedController.inner)."""
    close = getattr(ctrl, "close", None) or getattr(getattr(ctrl, "inner", None), "close", None)
    if close is not None:
        close()


def build_recorder(scenario: sc.Scenario, s: RunSetup, out=None) -> Recorder:
    """The run's :class:`~cosim.loop.observers.Recorder` and its companions, streaming into ``out``.

    With ``out`` the time series streams into that run folder as the run goes
    (:class:`cosim.storage.chunks.ChunkWriter`; memory bounded whatever the duration, a run the
    disk cannot hold refused before it starts); without it the recorder keeps the run in memory.
    On an error the plant and the controller are freed.
    """
    from cosim.storage.chunks import open_sink

    r = scenario.run
    declared = s.controller.sample
    snap_every = max(1, round(r.snapshot_every / r.step))
    sizes = dict(n_params=declared.theta.size, n_nodes=declared.node_ranges.shape[1])
    # A plant that cannot tell f (an FMU without drift variables): no f, rms_f null.
    drift = s.plant.drift if getattr(s.plant, "has_drift", True) else None
    try:
        sink = None if out is None else open_sink(out, r.n_steps, r.record_every, snap_every, scenario.plant.n,
                                                  drift is not None, **sizes, has_d=s.disturbance is not None)
    except BaseException:
        s.plant.close()
        close_controller(s.controller)
        raise
    p = scenario.plant
    alpha = scenario.controller.alpha_values(p.n_q) if p.order == 2 else ()
    plan = RecordingPlan(r.n_steps, r.record_every, p.n, r.step, r.steady_from,
                         snapshot_every=snap_every, n_u=len(s.plant.input_names), alpha=alpha, **sizes)
    rec = Recorder(plan, drift=drift, sink=sink, disturbance=s.disturbance)
    rec.u_map = getattr(s.plant, "sent_inputs", None)      # an FMU's integer inputs: what it got
    rec.clip_counts = s.controller.counts if hasattr(s.controller, "clipped_summary") else None
    rec.step_response = tracker_for(scenario.reference, scenario.plant.n)
    rec.companions = companions(s.controller, s.plant, r.n_steps, r.record_every,
                                scenario.plant.observe_nonfinite)
    return rec
