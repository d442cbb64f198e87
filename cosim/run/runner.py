"""One run from (scenario, seed): build the objects, simulate, write the results.

Random draws come from the seed through independent ``numpy.random.Generator``
streams, ``SeedSequence(seed).spawn(3)`` → (initial state, reference,
controller initialisation), so that for a given seed ``x(0)`` and the
trajectory are the same whatever the controller (whose draw count differs)
and a run is reproducible from (scenario, seed) alone.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.config.plant import one_or
from cosim.errors import ConfigError
from lbkan_fmu.errors import RunError
from cosim.loop.master import FAILED, Outcome, simulate
from cosim.run.companions import companion_arrays, companions, metrics_checked, write_strings
from cosim.run.plant_setup import build_plant, initial_state
from cosim.loop.observers import Recorder
from cosim.loop.reference import Sinusoid
from cosim.loop.step_size import check_step
from cosim.storage.init_files import load_init
from cosim.storage.run_folder import write_run


#: Names of the loops a run can take (summary.json ``"loop"``; ``fmu-compiled``: :mod:`cosim.loop.fmu_fast`).
FUSED, FMU_COMPILED, GENERIC = "fused", "fmu-compiled", "generic"
LOOPS = (FUSED, FMU_COMPILED, GENERIC)

_log = logging.getLogger(__name__)


@dataclass
class RunSetup:
    """The objects of one run and the draws that made them."""

    plant: object
    controller: object
    reference: Sinusoid
    x0: np.ndarray | None
    x0_source: str = "given"    # "given", "drawn" or "fmu" (the plant's own: x0 None)


def streams(seed: int):
    """The three generators of a run: ``(plant, reference, controller)``."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]


def build_network(scenario: sc.Scenario, kind: str):
    """The network description of the Lyapunov-based controller ``kind`` and its config table."""
    c = scenario.controller
    if kind == "lbkan":
        from lbkan_fmu.networks.kan import KAN

        cfg = c.lbkan
        return KAN(cfg.widths, cfg.grid_size, cfg.spline_order, cfg.grid_ranges), cfg
    if kind == "lbdnn":
        from lbkan_fmu.networks.dnn import DNN

        return DNN(c.lbdnn.widths), c.lbdnn
    if kind == "lblstm":
        from lbkan_fmu.networks.lstm import LSTM

        return LSTM(scenario.plant.n, c.lblstm.units), c.lblstm
    raise ConfigError(f"unknown controller {kind!r}; valid: {', '.join(sc.CONTROLLER_KINDS)}")


#: Controllers that have a parameter vector to initialise.
NETWORK_KINDS = ("lbkan", "lbdnn", "lblstm")


def architecture(scenario: sc.Scenario, kind: str) -> dict:
    """The scenario's network ``kind`` as a JSON-ready dict (what an initialisation file must match)."""
    c = scenario.controller
    if kind == "lbkan":
        k = c.lbkan
        return {"widths": list(k.widths), "grid_size": k.grid_size, "spline_order": k.spline_order,
                "grid_ranges": [list(r) for r in k.grid_ranges]}
    if kind == "lbdnn":
        return {"widths": list(c.lbdnn.widths)}
    if kind == "lblstm":
        return {"n": scenario.plant.n, "units": c.lblstm.units}
    raise ConfigError(f"controller {kind!r} has no parameters to initialise; valid: {', '.join(NETWORK_KINDS)}")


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
    from lbkan_fmu.controller import LawGains, LyapunovController

    c = scenario.controller
    kind = kind or c.kind
    if kind == "lqr":
        return _build_lqr(scenario, plant)
    if kind == "fmu":
        from cosim.run.fmu_controller import FMUController

        return FMUController(c.fmu, scenario.run.step, scenario.run.t0)
    if kind == "none":
        from lbkan_fmu.constant import ConstantInput

        n_u = len(plant.input_names) if plant is not None else scenario.plant.n
        u = c.u_const if len(c.u_const) != 1 else c.u_const * n_u
        if u and len(u) != n_u:
            raise ConfigError(f"{scenario.source}: controller.u_const: expected {one_or(n_u)} (one per plant "
                              f"input: {', '.join(plant.input_names) if plant else n_u}), got {len(u)}")
        return ConstantInput(scenario.plant.n, u or [0.0] * n_u)
    net, cfg = build_network(scenario, kind)
    if theta0 is None and cfg.init:
        theta0 = load_init(cfg.init, kind, architecture(scenario, kind), net.num_params)
    if theta0 is None:
        theta0 = net.init_params(rng, c.init_low, c.init_high)
    theta0 = _into_ball(theta0, c.theta_bar, cfg.init or f"U({c.init_low:g}, {c.init_high:g})^{net.num_params}")
    gains = LawGains(k_e=c.k_e, k_s=c.k_s, gamma=cfg.gamma, theta_bar=c.theta_bar)
    return LyapunovController(net, scenario.run.step, theta0, gains, name=kind)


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


def _build_lqr(scenario: sc.Scenario, plant):
    from lbkan_fmu import linear

    q = scenario.controller.lqr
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


def setup(scenario: sc.Scenario, seed: int, kind: str | None = None, log_file=None) -> RunSetup:
    plant_rng, ref_rng, ctrl_rng = streams(seed)
    n = scenario.plant.n
    p = scenario.plant
    reference = Sinusoid.draw(scenario.reference, n, ref_rng)
    plant = build_plant(p, scenario.run.t0, log_file, scenario.source)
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
    return RunSetup(plant, controller, reference, x0, x0_source)


def close_controller(ctrl) -> None:
    """Free an FMU controller's instance, also behind the input map (ActuatedController.inner)."""
    close = getattr(ctrl, "close", None) or getattr(getattr(ctrl, "inner", None), "close", None)
    if close is not None:
        close()


def execute(scenario: sc.Scenario, seed: int, fast: bool = True, kind: str | None = None, observers=(),
            log_file=None, out: Path | None = None):
    """Run one seeded scenario with the controller ``kind``; return ``(summary, recorder, outcome, setup)``.

    ``observers`` are extra observers (they make the run take the generic
    loop); ``log_file`` receives an FMU plant's log messages.  With ``out``
    the time series streams into that run folder as the run goes
    (:class:`cosim.storage.chunks.ChunkWriter`; memory bounded whatever the
    duration, a run the disk cannot hold refused before it starts) and
    :func:`write_results` completes the folder; without it the recorder keeps
    the whole run in memory.

    The summary's ``"loop"`` names the loop that ran (:data:`LOOPS`): ``"fused"``
    (:func:`cosim.loop.fused.try_fused`, the built-in plant), ``"fmu-compiled"``
    (:func:`cosim.loop.fmu_fast.try_fmu_compiled`, an FMU plant), both with a Lyapunov-based
    controller, or ``"generic"`` (:func:`cosim.loop.master.simulate`) with ``"loop_reason"``
    saying why.  Where the objects would have fitted a compiled loop (extra observers, an FMU's
    features), the reason is also logged as a warning; ``fast=False`` and other controllers are not.
    """
    from cosim.loop.fused import fused_unfit, try_fused
    from cosim.storage.chunks import open_sink

    s = setup(scenario, seed, kind, log_file)
    r = scenario.run
    ctrl = s.controller
    declared = ctrl.sample
    snap_every = max(1, round(r.snapshot_every / r.step))
    sizes = dict(n_params=declared.theta.size, n_nodes=declared.node_ranges.shape[1])
    # A plant that cannot tell f (an FMU without drift variables): no f, rms_f null.
    drift = s.plant.drift if getattr(s.plant, "has_drift", True) else None
    try:
        sink = None if out is None else open_sink(out, r.n_steps, r.record_every, snap_every, scenario.plant.n,
                                                  drift is not None, **sizes)
    except BaseException:
        s.plant.close()
        close_controller(ctrl)
        raise
    rec = Recorder(r.n_steps, r.record_every, scenario.plant.n, r.step, r.steady_from, drift=drift,
                   snapshot_every=snap_every, sink=sink, n_u=len(s.plant.input_names), **sizes)
    rec.u_map = getattr(s.plant, "sent_inputs", None)      # an FMU's integer inputs: what it got
    rec.companions = companions(s.controller, s.plant, r.n_steps, r.record_every,
                                scenario.plant.observe_nonfinite)
    fmu = fast and scenario.plant.kind == "fmu"
    if not fast:
        reason = "fast path off (fast=False)"
    elif fmu:   # an FMU plant's compiled loop, or why not (logged where the controller would have fitted)
        from cosim.loop.fmu_fast import fmu_reason, try_fmu_compiled
        reason = fmu_reason(s.plant, ctrl, s.reference, [rec, *rec.companions, *observers])
    elif hasattr(ctrl, "clipped_summary"):      # expected, not warned about
        reason = "input map or actuator limits ([plant] u_min, u_max, input_*): applied by the generic loop"
    else:
        reason = fused_unfit(s.plant, ctrl, s.reference, [rec])
    observers = [*rec.companions, *observers]
    start = time.perf_counter()
    try:
        check_step(r.step, ctrl, rec)       # the run owns h: the controller's and the recorder's copies agree
        outcome = None
        if fmu and not reason:
            outcome = try_fmu_compiled(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec, *observers],
                                       s.x0, state_limit=r.state_limit)
            reason = "" if outcome is not None else "try_fmu_compiled declined"
        elif not reason:
            if observers:
                reason = f"extra observers ({', '.join(type(o).__name__ for o in observers)})"
            else:
                outcome = try_fused(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec], s.x0,
                                    state_limit=r.state_limit)
                reason = "" if outcome is not None else "try_fused declined"
            if reason:
                _log.warning("%s on %s: generic loop, not the fused one: %s", ctrl.name, scenario.plant.kind,
                             reason)
        if outcome is None:
            try:
                outcome = simulate(s.plant, ctrl, s.reference, r.t0, r.step, r.n_steps, [rec, *observers], s.x0,
                                   state_limit=r.state_limit)
            except RunError as exc:     # an FMI Error or Fatal: the samples up to the last good step are kept
                outcome = Outcome(rec.steps, r.t0 + rec.steps * r.step, FAILED, str(exc))
    except BaseException:
        if rec.sink is not None:
            rec.sink.discard()
        raise
    finally:
        try:
            s.plant.close()
        finally:
            close_controller(ctrl)
    wall = time.perf_counter() - start - outcome.compile_s
    outcome = metrics_checked(outcome, rec)
    final = ctrl.sample
    t_last = _last_sample_time(outcome, rec, r)
    if t_last is not None:      # a run that ended early: θ̂ where it stopped (a full run's last snapshot)
        rec.final_snapshot(t_last, final)
    summary = {
        "controller": ctrl.name,
        "seed": int(seed),
        "status": outcome.status,
        "message": outcome.message,
        "steps": outcome.steps,
        "t_end": outcome.t_end,
        "t_last_good": t_last,
        "loop": GENERIC if reason else FMU_COMPILED if fmu else FUSED,
        "loop_reason": reason,
        **rec.metrics(),
        "theta_norm_final": _final_norm(final, outcome.steps < r.n_steps),
        "wall_s": wall,
        "compile_s": outcome.compile_s, "compiled": outcome.compiled,
        "steps_per_s": outcome.steps / wall if wall > 0 else float("inf"),
        "x0": None if s.x0 is None else s.x0.tolist(), "x0_source": s.x0_source,
        "reference": {"a": s.reference.a.tolist(), "b": s.reference.b.tolist(), "c": s.reference.c.tolist()},
        "scenario": scenario.source,
    }
    if hasattr(ctrl, "clipped_summary"):
        summary.update(ctrl.clipped_summary())
    if hasattr(s.plant, "event_times"):
        summary["event_times"] = list(s.plant.event_times)
    return summary, rec, outcome, s


def _final_norm(sample, early: bool) -> float:
    """``theta_norm_final``: the controller's ‖θ̂‖; for a run that ended early, the norm of the θ̂ its
    final snapshot holds (:meth:`cosim.loop.observers.Recorder.final_snapshot`), whatever loop ran."""
    if early and np.size(sample.theta):
        return float(np.linalg.norm(sample.theta))
    return float(sample.theta_norm)


def _last_sample_time(outcome: Outcome, rec: Recorder, r) -> float | None:
    """The time of the last sample kept: ``t0 + (steps − 1) h``, or where the plant ended the run when
    the state it reached is kept beside its last step (:func:`cosim.loop.master.ended_by_plant`)."""
    if rec.steps > outcome.steps:
        return outcome.t_end
    return r.t0 + (outcome.steps - 1) * r.step if outcome.steps else None


def write_results(out: Path, scenario: sc.Scenario, summary: dict, rec: Recorder) -> None:
    """The run folder ``out`` (:func:`cosim.storage.run_folder.write_run`) of a run and its Recorder
    (whose time series, when it streamed into ``out``, is assembled there)."""
    if rec.sink is not None:
        rec.sink.append(companion_arrays(rec), {})
        rec.sink.close()
        write_run(out, scenario, summary)
    else:
        write_run(out, scenario, summary, {**rec.arrays(), **companion_arrays(rec)}, rec.snapshots())


def run_folder(scenario: sc.Scenario, seed: int, out: Path, kind: str | None = None, progress=None) -> dict:
    """One run streamed into the run folder ``out``; return its summary (a child process's task).

    ``progress``: the shared double an FMU plant's run reports its time to (:mod:`cosim.run.isolate`)."""
    from cosim.storage.names import FMU_LOG, make_dir

    fmu = scenario.plant.kind == "fmu"
    observers = []
    if progress is not None and fmu:
        from cosim.run.isolate import ProgressObserver      # (multiprocessing: only for an FMU run's child)

        observers = [ProgressObserver(progress)]
    log_file = make_dir(out) / FMU_LOG if fmu else None
    summary, rec, _, s = execute(scenario, seed, kind=kind, observers=observers, log_file=log_file, out=out)
    write_strings(out, s.plant)
    write_results(out, scenario, summary, rec)
    return summary
