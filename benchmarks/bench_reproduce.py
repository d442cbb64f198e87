"""``lbkan-fmu reproduce`` of this tree against another tree's, alternated in one sitting (issue 31).

Each measured run is a fresh process, ``python -m cosim.cli reproduce --workers W --out TMP``
(``--quick`` with ``--quick 1``), with ``PYTHONPATH`` set to its tree and its own numba cache (under
``$LBKAN_FMU_CACHE_DIR``, default ``$TMPDIR/bench-reproduce-numba``: each tree's in a folder of its own);
before the pairs one ``reproduce --quick`` per tree fills the caches, so no timed run compiles.
Each pair runs the other tree, this tree's default (the searches screened) and, with ``--exact 1``,
this tree's ``reproduce --exact``, in that order.  For each run it takes the wall time and the
CPU time of the child (user + system, ``resource.getrusage(RUSAGE_CHILDREN)``, which counts the
child's threads): on a loaded machine the CPU time is the figure that means something.

Table I unchanged: the three ``init-<network>.npz`` of every run must hold the other tree's
winner (``best_index``, ``best_cost``, ``theta0`` bit for bit) and ``table1.csv`` must be the
same text; the summary says so, or which file differs.

Prints one summary line: the ratios new/old of the wall and of the CPU time, medians of the
pairs' ratios (each pair's, in brackets), with the calibration (``python -m timeit
"sum(range(10**7))"``, ms, before and after) and the load average beside them.

Usage: ``python benchmarks/bench_reproduce.py [--old /tmp/old] [--pairs 2] [--workers 2] [--quick 0]``
``[--exact 1]``
"""

from __future__ import annotations

import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
NETWORKS = ("lbkan", "lbdnn", "lblstm")
#: The numba cache of both trees: each keeps its own folder in it, named after its sources' hash.
CACHE = os.environ.get("LBKAN_FMU_CACHE_DIR") or f"{tempfile.gettempdir()}/bench-reproduce-numba"
#: The entries of an init file that say which candidate won (the same in both trees).
WINNER = ("best_index", "best_cost", "theta0")


def calibration_ms() -> float:
    """``python -m timeit "sum(range(10**7))"``'s best loop, ms (about 120 on a quiet machine)."""
    out = subprocess.run([sys.executable, "-m", "timeit", "sum(range(10**7))"], check=True, capture_output=True,
                         text=True).stdout
    value, unit = re.search(r"([\d.]+) (\w+) per loop", out).groups()
    return float(value) * {"sec": 1e3, "msec": 1.0, "usec": 1e-3}[unit]


def child_cpu() -> float:
    """User + system CPU seconds of the waited-for children so far."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def reproduce(tree: Path, out: Path, workers: int, quick: bool, exact: bool) -> tuple[float, float]:
    """``(wall s, CPU s)`` of one ``reproduce`` of ``tree`` into ``out``, a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(tree), "LBKAN_FMU_CACHE_DIR": CACHE}
    cmd = [sys.executable, "-m", "cosim.cli", "reproduce", "--workers", str(workers), "--out", str(out)]
    cmd += ["--quick"] * quick + ["--exact"] * exact
    cpu, start = child_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"bench_reproduce: {' '.join(cmd)} in {tree} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall, child_cpu() - cpu


def differences(ref: Path, got: Path) -> list[str]:
    """What of Table I differs between two reproduce folders: winners of the init files, table1.csv."""
    bad = []
    for kind in NETWORKS:
        a, b = np.load(ref / f"init-{kind}.npz"), np.load(got / f"init-{kind}.npz")
        bad += [f"init-{kind}.npz {k}" for k in WINNER if a[k].tobytes() != b[k].tobytes()]
    if (ref / "table1.csv").read_text() != (got / "table1.csv").read_text():
        bad.append("table1.csv")
    return bad


def main() -> None:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from options import options

    args = options(__doc__, old="/tmp/old", pairs=2, workers=2, quick=0, exact=1)
    old = Path(args.old).resolve()
    runs = [("old", old, False), ("new", HERE, False)] + [("exact", HERE, True)] * bool(args.exact)
    cal = calibration_ms()
    times = {name: [] for name, _, _ in runs}
    bad = set()
    with tempfile.TemporaryDirectory() as tmp:
        for name, tree, exact in runs:                  # fill each tree's numba cache
            reproduce(tree, Path(tmp) / f"warm-{name}", args.workers, True, exact)
        for p in range(args.pairs):
            for name, tree, exact in runs:
                out = Path(tmp) / f"{name}-{p}"
                times[name].append(reproduce(tree, out, args.workers, bool(args.quick), exact))
                if name != "old":
                    bad.update(f"{name}: {d}" for d in differences(Path(tmp) / f"old-{p}", out))
    load = os.getloadavg()[0]
    cal_after = calibration_ms()

    def ratio(name: str, i: int) -> tuple[float, list[float]]:
        pairs = [n[i] / o[i] for n, o in zip(times[name], times["old"])]
        return statistics.median(pairs), pairs

    size = "--quick" if args.quick else "defaults (1000 x 60 s searches, 20 runs)"
    parts = []
    for name in times:
        if name == "old":
            continue
        (w, wp), (c, cp) = ratio(name, 0), ratio(name, 1)
        label = "reproduce" if name == "new" else "reproduce --exact"
        parts.append(f"{label}/old: wall {w:.3f} [{', '.join(f'{v:.3f}' for v in wp)}], "
                     f"CPU {c:.3f} [{', '.join(f'{v:.3f}' for v in cp)}]")
    walls = "; ".join(f"{n} " + "/".join(f"{t[0]:.1f}" for t in v) + " s" for n, v in times.items())
    cpus = "; ".join(f"{n} " + "/".join(f"{t[1]:.1f}" for t in v) + " s" for n, v in times.items())
    print(f"bench_reproduce {size}, {args.workers} workers, {args.pairs} pairs against {old}: {'; '.join(parts)} "
          f"(walls {walls}; CPU {cpus}); Table I {'the same' if not bad else 'DIFFERS: ' + ', '.join(sorted(bad))}; "
          f"calibration {cal:.0f} -> {cal_after:.0f} ms, load average {load:.2f}")


if __name__ == "__main__":
    main()
