"""Per-step figures of this tree and another one (an older commit's `git worktree`) in one sitting.

Each round runs :func:`bench_step.per_step_us` of both trees, the fused loop
and the generic master, in one fresh process per tree.  By default the two
processes run at once, one pinned to each core, the cores swapped every
round: on a VM whose speed drifts by tens of per cent from minute to minute,
both trees then see the same minute.  ``--serial 1`` alternates them instead
(old, new, old, new …), unpinned.

Prints every round and the medians over the rounds.  The other tree needs a
``benchmarks/bench_step.py`` with ``per_step_us(steps, fast, reps)`` (every
tree since d0b7940 has it).

``--search 1`` times a step of the Monte Carlo search's block instead
(``--candidates`` × ``--horizon`` s, default 48 × 2 s, Lb-KAN and Lb-LSTM,
the thread's CPU time, median of ``--reps``, µs per candidate-step; both
trees' J are compared and must be the same doubles).  A 2-s block sees the
start of a run only: no Lb-KAN lane comes near the ball ‖θ̂‖ = θ̄ before
~10 s, and the features of 40 lanes spread over more knot spans later
(``init-search`` scores 60 s; ``--horizon 60`` is that block).  Trees before
the search's restructuring (d0b7940) lack the child's imports: compare them
with whole ``init-search`` runs, one pinned to each core
(``taskset -c 0 lbkan-fmu init-search --controller lbkan --workers 1`` in
each tree at once, ``PYTHONPATH`` set to it).

``--callgrind 1`` counts instructions instead, which the machine's load does
not change: each tree's run of 1000 and of 3000 steps under ``valgrind
--tool=callgrind``, instrumented only around the run (``callgrind_control``,
after a warm-up that loads the compiled code); the difference over 2000
steps is the instructions per step, the set-up cancelling out.  Two runs at
a time, about 15 minutes in all.

Usage: ``git worktree add /tmp/old d0b7940 && python benchmarks/bench_trees.py --other /tmp/old``
``[--rounds 4] [--reps 5] [--steps 100000] [--generic-steps 20000] [--serial 0] [--search 0]``
``[--candidates 48] [--horizon 2] [--callgrind 0]``
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import callgrind                # (this folder: the scripts run as `python benchmarks/...`)
from options import options

HERE = Path(__file__).resolve().parents[1]

_CHILD = ("import sys; sys.path.insert(0, 'benchmarks'); from bench_step import per_step_us; "
          "print(per_step_us({steps}, True, {reps}), per_step_us({gsteps}, False, {reps}))")

#: ``--search 1``: µs per candidate-step of a block of each network, and a hash of the J.
_SEARCH_CHILD = """
import hashlib, statistics, time
import numpy as np
from cosim.config import scenario as sc
from cosim.loop.search_lanes import BLOCK_COSTS
from cosim.studies.init_search import draw_candidates, search, search_problem
scen, out, digest = sc.Scenario(), [], hashlib.sha256()
for kind in ("lbkan", "lblstm"):
    search(scen, kind, 2, 0.01)                                   # load the compiled code
    problem = search_problem(scen, kind, {horizon}, 10**6)
    thetas = draw_candidates(scen, kind, {cands}, 10**6)
    block, us = BLOCK_COSTS[problem.kind], []
    for _ in range({reps}):
        thT = np.ascontiguousarray(thetas.T)
        start = time.thread_time()
        J = block(thT, problem)
        us.append((time.thread_time() - start) / ({cands} * problem.n_steps) * 1e6)
    digest.update(J.tobytes())
    out.append(statistics.median(us))
print(digest.hexdigest()[:16], *out)
"""
#: The two figures a round prints, by mode.
LABELS = {False: ("fused", "generic"), True: ("lbkan block", "lblstm block")}


#: One run under callgrind: ``python -c _COUNTED fused|generic STEPS`` (instrumented around the run only).
_COUNTED = """
import os, subprocess, sys
try:
    from cosim.config import scenario as sc
    from cosim.run.runner import execute
except ImportError:                         # the layout before the restructuring (d0b7940)
    from cosim import scenario as sc
    from cosim.runner import execute
fast, steps = sys.argv[1] == "fused", int(sys.argv[2])
scen = sc.Scenario().replace(run__duration=steps * 1e-3)
execute(scen.replace(run__duration=0.01), 0, fast=fast)
toggle = lambda on: subprocess.run(["callgrind_control", "-i", on, str(os.getpid())], check=True,
                                   capture_output=True)
toggle("on")
execute(scen, 0, fast=fast)
toggle("off")
"""


def counted(trees: dict) -> None:
    """Instructions per step of each tree's fused and generic loop (module docstring)."""
    if not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        sys.exit("bench_trees: --callgrind 1 needs valgrind and callgrind_control on PATH")
    out = Path(tempfile.mkdtemp(prefix="bench_trees_"))
    per_step = {}
    for mode in ("fused", "generic"):
        counts = {}
        for steps in (1000, 3000):
            procs = {name: subprocess.Popen(
                ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}/{name}.out",
                 sys.executable, "-c", _COUNTED, mode, str(steps)], cwd=tree,
                env={**os.environ, "PYTHONPATH": str(tree), **callgrind.ONE_BLAS_THREAD}, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True) for name, tree in trees.items()}
            for name, p in procs.items():
                _, err = p.communicate()
                got = re.search(r"Collected : (\d+)", err)
                if p.returncode != 0 or not got:
                    sys.exit(f"bench_trees: the callgrind run in {trees[name]} failed (exit {p.returncode})")
                counts[name, steps] = int(got.group(1))
        for name in trees:
            per_step[name, mode] = (counts[name, 3000] - counts[name, 1000]) / 2000
            print(f"{name} {mode}: {per_step[name, mode]:,.0f} instructions per step", flush=True)
    for mode in ("fused", "generic"):
        print(f"new / old, {mode}: {per_step['new', mode] / per_step['old', mode]:.3f} (instructions)")


def start(tree: Path, cpu: int | None, args) -> subprocess.Popen:
    """One tree's measuring process, on core ``cpu`` (None: unpinned)."""
    code = (_SEARCH_CHILD.format(reps=args.reps, horizon=float(args.horizon), cands=args.candidates) if args.search else
            _CHILD.format(steps=args.steps, gsteps=args.generic_steps, reps=args.reps))
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.Popen([sys.executable, "-c", code], cwd=tree, env=env, stdout=subprocess.PIPE, text=True,
                            preexec_fn=pin)


def figures(proc: subprocess.Popen, tree: Path) -> tuple[float, float, str]:
    """``(fused µs, generic µs, "")`` a step, or with ``--search 1`` the two blocks' µs and the hash of their J,
    as the process printed them."""
    out, _ = proc.communicate()
    if proc.returncode != 0:
        sys.exit(f"bench_trees: the run in {tree} failed (exit {proc.returncode})")
    words = out.split()
    return float(words[-2]), float(words[-1]), (words[-3] if len(words) >= 3 else "")


def main() -> None:
    args = options(__doc__, other="", rounds=4, reps=5, steps=100_000, generic_steps=20_000, serial=0,
                   search=0, candidates=48, horizon=2.0, callgrind=0)
    if not args.other or not (Path(args.other) / "benchmarks" / "bench_step.py").is_file():
        sys.exit("bench_trees: --other must name a tree of this project with benchmarks/bench_step.py "
                 f"(e.g. a `git worktree add /tmp/old d0b7940`), got {args.other!r}")
    trees = {"old": Path(args.other).resolve(), "new": HERE}
    if args.callgrind:
        return counted(trees)
    concurrent = not args.serial and hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) >= 2
    cores = sorted(os.sched_getaffinity(0))[:2] if concurrent else [None, None]
    rows = {"old": [], "new": []}
    a, b = LABELS[bool(args.search)]
    for i in range(args.rounds):
        cpu = dict(zip(("old", "new"), cores if i % 2 == 0 else cores[::-1]))
        if concurrent:
            procs = {name: start(tree, cpu[name], args) for name, tree in trees.items()}
            got = {name: figures(p, trees[name]) for name, p in procs.items()}
        else:
            got = {name: figures(start(tree, None, args), tree) for name, tree in trees.items()}
        if args.search and got["old"][2] != got["new"][2]:
            sys.exit(f"bench_trees: the two trees' search costs J differ (hashes {got['old'][2]}, {got['new'][2]})")
        for name in rows:
            rows[name].append(got[name])
        print(f"round {i + 1}: " + "   ".join(
            f"{name}{'' if cpu[name] is None else f' (cpu {cpu[name]})'}: {a} {f:.3f} {b} {g:.3f} us/step"
            for name, (f, g, _) in got.items()), flush=True)
    for name, tree in trees.items():
        first = statistics.median(r[0] for r in rows[name])
        second = statistics.median(r[1] for r in rows[name])
        print(f"{name} ({tree}): median {a} {first:.3f} us/step, {b} {second:.3f} us/step")
    ratio = lambda k: statistics.median(r[k] for r in rows["new"]) / statistics.median(r[k] for r in rows["old"])
    rounds = lambda k: statistics.median(n[k] / o[k] for n, o in zip(rows["new"], rows["old"]))
    print(f"new / old: {a} {ratio(0):.3f} (median of the rounds' ratios {rounds(0):.3f}), {b} {ratio(1):.3f} "
          f"({rounds(1):.3f}) ({'pinned pairs' if concurrent else 'alternated'}, {args.rounds} rounds of "
          f"{args.reps} runs{'; the same J in both' if args.search else ''})")


if __name__ == "__main__":
    main()
