"""Speed of the Monte Carlo initialisation search (``lbkan-fmu init-search``) and of a full ``reproduce``.

Prints, after a warm-up that compiles the kernels or loads them from the JIT cache:

* µs per candidate-step of each network's block loop on one thread (a
  block of ``--block`` candidates × ``--short`` s, repeated ``--reps``
  times: the minimum and the median of the thread's CPU time, so that a
  busy machine shows as the spread), beside the per-candidate loop
  (``serial_costs``, the reference the blocks equal bit for bit) and the
  ratio of the two, measured alternately in the same run;
* wall time of the full search of every network, ``--candidates`` ×
  ``--horizon`` s on ``--workers`` threads, measured (the issue's targets:
  25 s for Lb-KAN, 35 s for Lb-DNN and Lb-LSTM, 1000 × 60 s on two
  workers), with its µs per candidate-step (wall × workers / steps);
* the wall time of ``lbkan-fmu reproduce`` with its defaults, run once in a
  fresh process into a temporary folder (``--no-reproduce``: the three
  searches plus ``compare`` of 20 runs × 3 networks × 100 s estimated from
  the searches just measured and the fused step).

With ``--screen R`` instead: screened against ``--exact`` searches (:mod:`cosim.studies.screening`) of
each network and each of ``--seeds``, alternated ``R`` times (exact first, then screened, in each
round): the median walls and their ratio (the issue's targets: 0.65 for Lb-KAN, 0.75 for Lb-DNN and
Lb-LSTM), the median CPU times of the process (every worker thread's) and their ratio (the figure a
loaded machine hardly moves), the observed ``δ = max |J_screen / J_exact − 1|`` over the candidates (both finite; and
whether the two diverge together), whether the winner and its ``J`` are the exact search's bit for
bit, how many candidates the verification would re-score with other ``δ`` (``1 + 2δ`` of the best
screening ``J``, at least 16), and the calibration (``sum(range(10**7))``, ms) before and after.

Per-candidate-step figures compare across sittings; wall times of one
sitting do not on a shared machine (say how busy it was: ``uptime``).

Usage: ``python benchmarks/bench_init_search.py [--reps 5] [--workers 2] [--candidates 1000] [--horizon 60]
[--block 64] [--short 2] [--kinds lbkan,lbdnn,lblstm] [--no-reproduce] [--screen 0] [--seeds 1000000]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from cosim.config import scenario as sc
from cosim.loop.search_lanes import BLOCK_COSTS, serial_costs
from cosim.studies.init_search import draw_candidates, search, search_problem

KINDS = ("lbkan", "lbdnn", "lblstm")
SEED = 10**6


def thread_us(fn, steps: int) -> float:
    """µs of this thread's CPU time per candidate-step of ``fn()`` (``steps`` candidate-steps)."""
    start = time.thread_time()
    fn()
    return (time.thread_time() - start) / steps * 1e6


def one_thread(scen, kind: str, block: int, horizon: float, reps: int) -> tuple[list[float], list[float]]:
    """``reps`` alternating timings of one block and of the same candidates one by one (µs per candidate-step)."""
    problem = search_problem(scen, kind, horizon, SEED)
    thetas = draw_candidates(scen, kind, block, SEED)
    block_costs = BLOCK_COSTS[problem.kind]
    n_serial = max(1, block // 4)                   # the per-candidate loop costs per candidate: fewer suffice
    serial_costs(thetas[:1], problem._replace(n_steps=10))     # compile or load it outside the timings
    batched, serial = [], []
    for _ in range(reps):
        thT = np.ascontiguousarray(thetas.T)
        batched.append(thread_us(lambda: block_costs(thT, problem), block * problem.n_steps))
        serial.append(thread_us(lambda: serial_costs(thetas[:n_serial], problem), n_serial * problem.n_steps))
    return batched, serial


def reproduce_wall(workers: int) -> float:
    """Wall time of ``lbkan-fmu reproduce`` with its defaults, a fresh process, output in a temporary folder."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim.cli", "reproduce", "--workers", str(workers),
                        "--out", os.path.join(tmp, "reproduce")], check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def calibration() -> float:
    """ms of ``sum(range(10**7))``, best of 3 (about 120 on a quiet machine)."""
    times = []
    for _ in range(3):
        start = time.perf_counter()
        sum(range(10**7))
        times.append(time.perf_counter() - start)
    return min(times) * 1e3


def screen_against_exact(scen, kinds, seeds, rounds: int, candidates: int, horizon: float, workers: int) -> None:
    """Print screened and exact searches side by side (module docstring, ``--screen``)."""
    from cosim.studies.screening import DEFAULT_VERIFY, DELTAS, verify_set

    print(f"screened vs --exact, {candidates} x {horizon:g} s, {workers} workers, {rounds} alternated rounds; "
          f"calibration {calibration():.0f} ms, load average {os.getloadavg()[0]:.2f}")
    for kind in kinds:
        walls = {True: [], False: []}
        cpus = {True: [], False: []}                # the process's CPU time, every thread's (the workers')
        deltas = []
        for seed in seeds:
            for _ in range(rounds if seed == seeds[0] else 1):      # the timed rounds: the first seed's
                res = {}
                for exact in (True, False):
                    start, cpu = time.perf_counter(), time.process_time()
                    res[exact] = search(scen, kind, candidates, horizon, seed, workers=workers, exact=exact)
                    if seed == seeds[0]:
                        walls[exact].append(time.perf_counter() - start)
                        cpus[exact].append(time.process_time() - cpu)
            e, s = res[True], res[False]
            both = np.isfinite(e.costs) & np.isfinite(s.costs)
            delta = float(np.max(np.abs(s.costs[both] / e.costs[both] - 1.0))) if both.any() else 0.0
            deltas.append(delta)
            same = e.index == s.index and e.cost == s.cost and np.array_equal(e.costs[s.verified], s.verified_costs)
            bands = ", ".join(f"{d:g}: {verify_set(s.costs, DEFAULT_VERIFY, d).size}" for d in (1e-2, 2e-2, 5e-2, 1e-1))
            print(f"  {kind:7s} seed {seed}: δ observed {delta:.3g} (stated {DELTAS[kind]:g}); diverged together "
                  f"{bool(np.array_equal(np.isinf(e.costs), np.isinf(s.costs)))}; winner {s.index} J {s.cost!r} "
                  f"{'= the exact search' if same else f'!= exact {e.index} J {e.cost!r}'}; "
                  f"{s.verified.size} re-scored (with δ = {bands})")
        me, ms = statistics.median(walls[True]), statistics.median(walls[False])
        ce, cs = statistics.median(cpus[True]), statistics.median(cpus[False])
        print(f"  {kind:7s} seed {seeds[0]}: exact {me:.1f} s, screened {ms:.1f} s wall (medians of "
              f"{', '.join(f'{v:.1f}' for v in walls[True])} / {', '.join(f'{v:.1f}' for v in walls[False])}): "
              f"ratio {ms / me:.3f}; CPU time (process, all threads) exact {ce:.1f} s, screened {cs:.1f} s: "
              f"ratio {cs / ce:.3f}; δ max over the seeds {max(deltas):.3g}; load average {os.getloadavg()[0]:.2f}")
    print(f"calibration after: {calibration():.0f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5, help="timings of the one-thread figures")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--horizon", type=float, default=60.0)
    ap.add_argument("--block", type=int, default=64, help="candidates of the one-thread figures")
    ap.add_argument("--short", type=float, default=2.0, help="horizon (s) of the one-thread figures")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--no-reproduce", action="store_true", help="estimate reproduce instead of running it")
    ap.add_argument("--screen", type=int, default=0, metavar="R",
                    help="screened vs --exact searches, R alternated rounds (module docstring)")
    ap.add_argument("--seeds", default=str(SEED), help="search seeds of --screen (comma-separated)")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    scen = sc.Scenario()
    for kind in kinds:                                      # compile or load the JIT cache
        search(scen, kind, 2, 0.01)
        search(scen, kind, 2, 0.01, exact=True)
    if args.screen:
        seeds = [int(v) for v in args.seeds.split(",")]
        screen_against_exact(scen, kinds, seeds, args.screen, args.candidates, args.horizon, args.workers)
        return
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the start; "
          f"workers {args.workers}")
    print(f"one thread, {args.block} candidates x {args.short:g} s, {args.reps} alternating timings "
          f"(CPU time of the thread: min / median; max/min shows the noise):")
    for kind in kinds:
        b, s = one_thread(scen, kind, args.block, args.short, args.reps)
        print(f"  {kind:7s} block {min(b):.3f} / {statistics.median(b):.3f} us per candidate-step (max/min "
              f"{max(b) / min(b):.2f}); one by one {min(s):.3f} / {statistics.median(s):.3f}; "
              f"block {statistics.median(s) / statistics.median(b):.2f}x faster")
    steps = args.candidates * round(args.horizon / scen.run.step)
    full = {}
    for kind in kinds:
        start = time.perf_counter()
        search(scen, kind, args.candidates, args.horizon, workers=args.workers)
        full[kind] = time.perf_counter() - start
        print(f"{kind:7s} search {args.candidates} x {args.horizon:g} s, {args.workers} workers: "
              f"{full[kind]:.1f} s wall ({full[kind] * args.workers / steps * 1e6:.3f} us per candidate-step "
              f"per worker), load average {os.getloadavg()[0]:.2f}")
    if args.no_reproduce:
        cmp_s = 20 * 3 * 100_000 * 2.5e-6 / args.workers
        total = sum(full.values()) + cmp_s
        print(f"reproduce estimate: the searches above + compare 20 runs x 3 networks x 100 s at 2.5 us/step "
              f"({cmp_s:.0f} s): {total:.0f} s (target 120 s)")
    else:
        wall = reproduce_wall(args.workers)
        print(f"lbkan-fmu reproduce (defaults, {args.workers} workers, fresh process): {wall:.0f} s wall "
              f"(target 120 s), load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
