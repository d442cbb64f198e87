"""Monte Carlo initialisation (docs/method.md §6): the best of many random ``θ̂(0)`` on one search scenario.

:func:`search` scores each candidate by the closed loop of ``lbkan-fmu run``
(plant, reference, control law, online update) started from it:

    J = ∫_0^horizon ‖f(x) − Φ̂‖² dt ≈ h Σ_{k=0}^{N−1} ‖f(x_k) − Φ̂_k‖²,  N = round(horizon / h),

the left Riemann sum of the Recorder's ``rms_f`` (``J = rms_f² · horizon``).
A candidate whose loop diverges (non-finite ``u`` or ``x``) gets ``J = inf``.

Seeding.  The search scenario is the run with seed ``search_seed``: ``x(0)``
and the reference are drawn by :func:`cosim.run.build.setup` from
:func:`cosim.run.build.streams` exactly as for that run.  The candidates are
one ``(C, p)`` draw ``U(init_low, init_high)`` from
``default_rng(SeedSequence([search_seed, 1]))``; candidate ``i`` is row
``i``, whatever the worker count or block size.  The default
:data:`DEFAULT_SEARCH_SEED` (10⁶) is far from the evaluation seeds
``0 … N−1`` of ``compare``; a seed in ``eval_seeds`` is refused.

Evaluation.  Blocks of 32 … 64 candidates advance together through the
network's loop of :data:`cosim.loop.search_lanes.BLOCK_COSTS` (candidate index innermost,
each lane bitwise equal to :func:`~cosim.loop.search_lanes.serial_costs`, the fused loop of
:mod:`cosim.loop.fused` keeping only the cost: :mod:`lbkan_fmu.networks.kan_batch`,
:mod:`~lbkan_fmu.networks.dnn_batch`, :mod:`~lbkan_fmu.networks.lstm_batch`).  The tasks go to
``workers`` threads (the kernels release the GIL); a candidate's cost
depends on nothing but its ``θ̂(0)``.

The result, :class:`~cosim.storage.init_files.SearchResult`, is written as an
initialisation file by :func:`cosim.storage.init_files.save_init`.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

import numpy as np

from cosim.config import scenario as sc
from cosim.errors import ConfigError, RunError
from cosim.loop import stop
from cosim.loop.search_lanes import BLOCK_COSTS, SearchLoop
from cosim.storage.init_files import SearchResult
from cosim.run.build import architecture, build_network
from cosim.studies.actuated_search import actuated, actuated_costs
from cosim.studies.screening import DEFAULT_VERIFY, DELTAS, screened_costs
from lbkan_fmu import registry

_log = logging.getLogger(__name__)

#: Search seed used when none is given: never one of compare's default seeds 0 … N−1.
DEFAULT_SEARCH_SEED = 10**6
#: Controllers that have a parameter vector to initialise.
KINDS = registry.networks()
#: Candidates per block to choose from, :func:`block_size` (measured, one thread, 30 s:
#: 16 → 1.12, 24 → 1.01, 32 → 0.98, 48 → 0.91 µs per candidate-step; 8 lanes are 2x slower).
BLOCK_SIZES = (32, 40, 48, 56, 64)


def without_init(scenario: sc.Scenario) -> sc.Scenario:
    """The scenario with no ``[controller.<network>] init`` files: a search draws its own ``θ̂(0)``
    (and must not need, or read, the file it may be about to write)."""
    import dataclasses

    c = scenario.controller
    tables = {k: dataclasses.replace(getattr(c, k), init="") for k in KINDS if getattr(getattr(c, k), "init", "")}
    return scenario.replace(controller=dataclasses.replace(c, **tables)) if tables else scenario


def normalised(scenario: sc.Scenario) -> sc.Scenario:
    """The scenario without what cannot change a search: run seed and ``[controller] kind`` fixed,
    no ``init`` files."""
    return without_init(scenario).replace(run__seed=0, controller__kind=KINDS[0])


def scenario_hash(scenario: sc.Scenario) -> str:
    """sha256 (hex) of :func:`cosim.config.scenario.dumps` of the :func:`normalised` scenario."""
    return hashlib.sha256(sc.dumps(normalised(scenario)).encode("utf-8")).hexdigest()


def check_search_seed(search_seed, eval_seeds=None) -> int:
    """``search_seed`` as an int; :class:`ConfigError` if negative or one of ``eval_seeds`` (e.g. a range)."""
    if isinstance(search_seed, bool) or int(search_seed) != search_seed or search_seed < 0:
        raise ConfigError(f"search seed must be an integer >= 0, got {search_seed!r}")
    search_seed = int(search_seed)
    if eval_seeds is not None and search_seed in eval_seeds:
        seeds = (f"{eval_seeds.start}..{eval_seeds.stop - 1}" if isinstance(eval_seeds, range)
                 else ", ".join(map(str, eval_seeds)))
        raise ConfigError(f"search seed {search_seed} is one of the evaluation seeds ({seeds}); the search "
                          f"scenario must differ from every evaluated one (default {DEFAULT_SEARCH_SEED})")
    return search_seed


def draw_candidates(scenario: sc.Scenario, kind: str, candidates: int, search_seed: int) -> np.ndarray:
    """The candidates ``U(init_low, init_high)``, shape ``(candidates, p)`` (module docstring)."""
    c = scenario.controller
    rng = np.random.default_rng(np.random.SeedSequence([search_seed, 1]))
    return rng.uniform(c.init_low, c.init_high, size=(candidates, _num_params(scenario, kind)))


def _num_params(scenario: sc.Scenario, kind: str) -> int:
    """``p`` of the scenario's network ``kind``, from its description (no controller is built)."""
    architecture(scenario, kind)                  # a kind without parameters: that error, not build_network's
    return build_network(scenario, kind)[0].num_params


def search_problem(scenario: sc.Scenario, kind: str, horizon: float, search_seed: int) -> SearchLoop:
    """The search scenario as the compiled loops take it (for :func:`evaluate`), from the objects a run
    with ``search_seed`` and duration ``horizon`` builds (:func:`cosim.run.build.setup`)."""
    from cosim.run.build import setup

    scen = without_init(scenario).replace(run__duration=horizon)
    s = setup(scen, search_seed, kind)
    s.plant.close()
    if not hasattr(s.controller, "network"):    # an ActuatedController: the blocks would ignore the limits
        raise ConfigError("init-search: the block loops apply no input map or actuator limits; search() scores "
                          "such a scenario through the generic loop (cosim.studies.actuated_search)")
    net, r = s.controller.network, scen.run
    ip, fp = net.packed()
    return SearchLoop(np.array(s.x0, dtype=float), float(r.t0), float(r.step), int(r.n_steps),
                      s.reference.params(), s.plant.params, int(net.kind), ip, fp, s.controller.gains.array(),
                      int(net.state_size), int(net.work().size), int(getattr(net, "n_nodes", 0)))


def block_size(candidates: int, workers: int) -> int:
    """Candidates per block: the size of :data:`BLOCK_SIZES` that ends soonest on ``workers`` threads.

    Padding and a last round with idle workers both cost; ties go to the
    larger block (cheaper per candidate).  Few candidates: one block per worker.
    """
    if candidates <= BLOCK_SIZES[0] * workers:
        return max(1, -(-candidates // workers))
    rounds = lambda b: -(-(-(-candidates // b)) // workers)        # ceil(ceil(C / b) / workers)
    return min(BLOCK_SIZES, key=lambda b: (rounds(b) * b, -b))


class SearchInterrupted(RunError):
    """A search stopped by SIGINT/SIGTERM before all candidates were scored."""


def evaluate(problem: dict, thetas: np.ndarray, workers: int = 1, progress=None, block: int | None = None,
             costs=None):
    """``J`` (C,) of every row of ``thetas`` (C, p) on ``problem`` (:func:`search_problem`).

    Blocks of ``block`` candidates (default :func:`block_size`; the last
    block is padded with copies of its first row) through the network's block
    loop (:data:`cosim.loop.search_lanes.BLOCK_COSTS`: every network has one),
    or ``costs(thT, problem)`` when given (the screening loop, :mod:`cosim.studies.screening`).
    ``progress(done, total)`` is called in this thread after each task.
    """
    C = thetas.shape[0]
    size = block or block_size(C, max(1, workers))
    block_costs = costs or BLOCK_COSTS[problem.kind]

    def task(lo):
        rows = thetas[lo:lo + size]
        thT = np.empty((thetas.shape[1], size))
        thT[:, :len(rows)] = rows.T
        thT[:, len(rows):] = rows[:1].T
        return block_costs(thT, problem)[:len(rows)]
    costs = np.empty(C)
    done = 0
    pool = ThreadPoolExecutor(max_workers=max(1, min(workers, -(-C // size))))
    try:
        futures = {pool.submit(task, lo): lo for lo in range(0, C, size)}
        costs[:] = np.nan                 # NaN: not evaluated (a search stopped by a signal)
        for fut in as_completed(futures):
            lo = futures[fut]
            costs[lo:lo + size] = fut.result()
            done += min(size, C - lo)
            if progress is not None:
                progress(done, C)
            if stop.requested():          # SIGINT/SIGTERM (cosim.loop.stop): no new block starts
                break
    finally:
        # Interrupted (Ctrl-C, an error in progress): drop the queued tasks; the
        # running ones cannot be stopped and end within a block.
        pool.shutdown(wait=True, cancel_futures=True)
    return costs


def search(scenario: sc.Scenario, kind: str, candidates: int = 1000, horizon: float = 60.0,
           search_seed: int = DEFAULT_SEARCH_SEED, workers: int | None = 1, progress=None, *, eval_seeds=None,
           block: int | None = None, exact: bool = False, verify: int = DEFAULT_VERIFY) -> SearchResult:
    """Score ``candidates`` random ``θ̂(0)`` of controller ``kind`` on the search scenario; keep the best.

    Parameters
    ----------
    scenario : Scenario
        The built-in plant, or an FMU plant with ``drift`` outputs (``J`` needs the true drift ``f``;
        :mod:`cosim.studies.fmu_search`: worker processes, one FMU each).  With an input map or
        actuator limits on the built-in plant, each candidate runs the generic loop with them
        (:mod:`cosim.studies.actuated_search`, worker processes).
    kind : str
        A network kind of :mod:`lbkan_fmu.registry` (:data:`KINDS`).
    candidates : int
    horizon : float
        Length of each scored run (s).
    search_seed : int
        Seed of the search scenario and of the candidates (module docstring).
    workers : int or None
        Threads (None: one per CPU); the result does not depend on it.
    progress : callable, optional
        ``progress(done, total)``, in the calling thread, as candidates finish.
    eval_seeds : container of int, optional
        The seeds the initialisation will be evaluated on; ``search_seed`` must not be one.
    block : int, optional
        Candidates per compiled block (the result does not depend on it).
    exact : bool
        Score every candidate with the exact loop (the search before screening, bit for bit).  Otherwise
        the built-in plant's blocks screen and the exact loop decides (:mod:`cosim.studies.screening`);
        an FMU plant's or an actuated plant's search is always exact.
    verify : int
        Candidates re-scored exactly at least, after screening (``init-search --verify``).

    Returns
    -------
    SearchResult
        The first candidate of least exact ``J`` (ties: lowest index); after screening ``costs`` holds
        the screening ``J`` (``screened``) and ``verified``, ``verified_costs`` the exact ones.
    """
    start = time.perf_counter()
    if kind not in KINDS:
        raise ConfigError(f"init-search: controller {kind!r} has no parameters to initialise; "
                          f"valid: {', '.join(KINDS)}")
    if scenario.plant.kind not in ("four_state", "fmu", "ssp"):
        raise ConfigError(f"init-search: needs the built-in four_state plant, an FMU or an SSP system that outputs "
                          f"its drift (J uses the true drift f(x)), got plant kind {scenario.plant.kind!r}")
    if isinstance(candidates, bool) or int(candidates) != candidates or candidates < 1:
        raise ConfigError(f"init-search: candidates must be an integer >= 1, got {candidates!r}")
    if not (np.isfinite(horizon) and horizon >= scenario.run.step):
        raise ConfigError(f"init-search: horizon must be a finite number >= the step {scenario.run.step:g} s, "
                          f"got {horizon!r}")
    if block is not None and int(block) < 1:
        raise ConfigError(f"init-search: block must be >= 1, got {block!r}")
    if isinstance(verify, bool) or int(verify) != verify or verify < 1:
        raise ConfigError(f"init-search: verify must be an integer >= 1, got {verify!r}")
    search_seed = check_search_seed(search_seed, eval_seeds)
    fmu = scenario.plant.kind in ("fmu", "ssp")     # its FMUs per worker process: cosim.studies.fmu_search
    # The built-in plant with an input map or limits: the generic loop per candidate, the limits honoured.
    limited = not fmu and actuated(scenario)
    if fmu:
        from cosim.studies.fmu_search import check_fmu_search, fmu_costs
        check_fmu_search(scenario)
    elif not limited:
        problem = search_problem(scenario, kind, float(horizon), search_seed)
    thetas = draw_candidates(scenario, kind, int(candidates), search_seed)
    workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    if fmu:
        costs = fmu_costs(without_init(scenario), kind, thetas, float(horizon), search_seed, workers, progress,
                          int(block) if block else block_size(int(candidates), workers))
    elif limited:
        _log.warning("init-search: %s: the input map or actuator limits are applied to every candidate, through "
                     "the generic loop (tens of µs a step, far slower than the blocks, which apply none)",
                     scenario.source)
        costs = actuated_costs(without_init(scenario), kind, thetas, float(horizon), search_seed, workers, progress)
    elif exact:
        costs = evaluate(problem, thetas, workers, progress, block and int(block))
    else:
        costs, verified, verified_costs = screened_costs(evaluate, problem, thetas, workers, progress,
                                                         block and int(block), int(verify), DELTAS[kind])
    screened = not (fmu or limited or exact)
    if stop.requested():
        done = int(np.count_nonzero(~np.isnan(costs)))
        raise SearchInterrupted(f"init-search: stopped by {stop.signal_name()} after {done} of {candidates} "
                                f"candidates; no initialisation file written (the best of a part of the draw "
                                f"is not the search's result)")
    decided = verified_costs if screened else costs
    if not np.isfinite(decided).any():
        raise RunError(f"init-search: all {candidates if not screened else len(decided)} {kind} candidates "
                       f"{'re-scored exactly ' if screened else ''}diverged on search seed {search_seed}")
    best = int(np.argmin(decided))
    cost = float(decided[best])
    if screened:
        best = int(verified[best])
    else:
        verified, verified_costs = np.zeros(0, dtype=np.int64), np.zeros(0)
    c = scenario.controller
    return SearchResult(
        theta0=thetas[best].copy(), cost=cost, index=best, costs=costs, kind=kind,
        architecture=architecture(scenario, kind), scenario_hash=scenario_hash(scenario),
        search_seed=search_seed, candidates=int(candidates), horizon=float(horizon),
        wall_s=time.perf_counter() - start, init_range=(c.init_low, c.init_high), step=float(scenario.run.step),
        scenario_toml=sc.dumps(normalised(scenario)), screened=screened, verified=verified,
        verified_costs=verified_costs)


def format_summary(result: SearchResult) -> str:
    """A few lines for the terminal: the best candidate and the distribution of ``J``."""
    costs = result.costs
    ok = costs[np.isfinite(costs)]
    lo, hi = result.init_range
    steps = result.candidates * max(1, round(result.horizon / result.step))
    diverged = f"; {costs.size - ok.size} diverged" if ok.size < costs.size else ""
    label = "J screen" if result.screened else "J       "
    lines = [
        f"{result.kind} init-search: {result.candidates} candidates θ̂(0) ~ U({lo:g}, {hi:g})^{result.num_params}, "
        f"J = ∫_0^{result.horizon:g} ‖f(x) − Φ̂‖² dt, search seed {result.search_seed}",
        f"  best      candidate {result.index}: J = {result.cost:.6g} "
        f"(rms_f {np.sqrt(result.cost / result.horizon):.4f})",
        f"  {label}  min {ok.min():.6g}, median {np.median(ok):.6g}, max {ok.max():.6g}{diverged}"]
    if result.screened:
        lines.append(f"  exact     {result.verified.size} candidates re-scored by the exact loop (screening J within "
                     f"a relative {DELTAS[result.kind]:g} of it); the best exact J wins")
    lines.append(f"  speed     {result.wall_s:.1f} s ({result.wall_s / steps * 1e6:.3f} µs per candidate-step)")
    return "\n".join(lines)
