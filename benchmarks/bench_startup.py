"""Where the wall time of ``lbkan-fmu run`` (the 100-s paper scenario, warm JIT cache) goes.

Every figure is the median over ``--reps`` fresh processes, after one run
that warms numba's cache (a cache miss in a measured run is reported):

* **interpreter**: ``python -c pass`` (start-up and teardown of a bare
  interpreter, the venv's ``site`` included);
* **imports**: every import the command does (``import cosim.cli`` and the
  lazy ones inside ``run``), timed at the outermost import — except those
  numba does while it loads compiled code, which count as the next item;
* **loading compiled code**: the time spent in numba's dispatchers fetching
  machine code from the cache (index lookup, unpickling, linking the object
  code), including the set-up of numba's memory runtime at the first load
  (:mod:`lbkan_fmu.numba_load`: a load sets up nothing more) and numba's
  compiler set-up if anything set it up (the registries of its lowering code:
  imports of numba's own modules; none in a warm run); the kernels loaded are listed;
* **loop**: ``summary.json``'s ``wall_s`` (the fused loop, chunk flushes included);
* **writing**: :func:`cosim.run.runner.write_results` (assembling the ``.npz``
  files, ``scenario.toml``, ``summary.json``);
* **rest**: building the scenario and the objects, printing — the run's
  time in ``main`` not in the items above;
* **exit**: what the process takes after ``main`` has finished (the
  interpreter's teardown, beyond a bare interpreter's);
* **the cyclic garbage collector**, across all the items: its passes and their time
  (:func:`cosim.cli.process.collector_paused`, where the tree has it, keeps it off while the run imports);
* the total wall time of the command as a user runs it, with
  ``python -m cosim.cli run`` and with the installed ``lbkan-fmu`` script
  (the venv's, next to ``sys.executable``, else the one on ``PATH``).

The split comes from an instrumented child, run as the console script
runs (``main()`` on ``sys.argv``; the instrumentation wraps numba's
``Dispatcher.compile``, the import machinery's ``_find_and_load`` and
``write_results``, and reports from an ``atexit`` handler; its own cost is a
few ms); the totals from plain ones.  Run it outside the source folder when
``PYTHONPATH`` names another tree (``python -c`` puts the current folder first).
The machine's speed is printed beside them (``python -m timeit
"sum(range(10**7))"``, best of 5) so that sittings can be compared.

"Warm" includes Python's bytecode cache: a user's installation has the
``.pyc`` of the project's modules (``pip install`` writes them, an editable
install writes them at the first import), so the children run without
``PYTHONDONTWRITEBYTECODE`` even where the shell sets it (this sandbox
does), and the warm-up run writes them; ``--no-bytecode`` measures the
other case (every project module compiled from source in every process;
``/usr/bin/time lbkan-fmu run`` gave 1.93–2.05 s that way against 1.80–1.88 s
with the cache, on the loaded VM of 2026-12-16).

Usage: ``python benchmarks/bench_startup.py [--reps 7] [--duration SECONDS] [--no-bytecode] [--modules | --floor]``
``[--other TREE [--pairs 15] [--other-cache DIR]]``
(``--other``: this tree's ``python -m cosim.cli run`` against another tree's, alternated run by run in
one sitting: the medians and their ratio, the figure a VM that slows down from minute to minute moves least.)
(``--modules``: what the run imports, by top-level package, with each package's own import time;
``--floor``: the wall of a process that only imports numpy and numba and sets up numba's memory runtime, what a load needs.)
(``bench_step.py`` imports :func:`cli_wall_s` from here.)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The instrumented child: ``python -c PROBE out [run options...]``; prints one JSON line.
#: Only built-in modules (sys, time) are imported before the timing starts.
PROBE = r"""
import sys, time, gc
T0 = time.perf_counter()
import _frozen_importlib as _bs
acc = {"imports": 0.0, "load": 0.0, "runtime_init": 0.0, "target_init": 0.0, "writing": 0.0, "gc": 0.0, "gc_n": 0}
_gc_start = [0.0]

def _gc_timed(phase, info):         # the cyclic collector's passes, whichever phase they fall in
    if phase == "start":
        _gc_start[0] = time.perf_counter()
    else:
        acc["gc"] += time.perf_counter() - _gc_start[0]
        acc["gc_n"] += 1

gc.callbacks.append(_gc_timed)
kernels, misses, state = [], [], {"depth": 0, "in_load": 0, "patched": False}
_find = _bs._find_and_load

def _patch_numba():
    from numba.core import base, dispatcher
    from numba.core.runtime import rtsys
    compile_ = dispatcher.Dispatcher.compile
    refresh = base.BaseContext.refresh
    initialize = type(rtsys).initialize

    def timed_compile(self, sig):
        before = sum(self._cache_misses.values())
        state["in_load"] += 1
        s = time.perf_counter()
        try:
            return compile_(self, sig)
        finally:
            state["in_load"] -= 1
            if not state["in_load"]:
                acc["load"] += time.perf_counter() - s
                kernels.append(self.py_func.__qualname__)
            if sum(self._cache_misses.values()) > before:
                misses.append(self.py_func.__qualname__)

    def timed_refresh(self):             # the first, outermost refresh: numba's target set-up
        first = not state.get("refreshed")
        state["refreshed"] = True
        s = time.perf_counter()
        try:
            return refresh(self)
        finally:
            if first:
                acc["target_init"] += time.perf_counter() - s

    def timed_initialize(self, ctx):     # the memory runtime's set-up (the first call does it)
        s = time.perf_counter()
        try:
            return initialize(self, ctx)
        finally:
            acc["runtime_init"] += time.perf_counter() - s

    dispatcher.Dispatcher.compile = timed_compile
    base.BaseContext.refresh = timed_refresh
    type(rtsys).initialize = timed_initialize

def _timed_find(name, import_):
    if state["depth"] or state["in_load"]:
        state["depth"] += 1
        try:
            return _find(name, import_)
        finally:
            state["depth"] -= 1
    state["depth"] = 1
    s = time.perf_counter()
    try:
        return _find(name, import_)
    finally:
        state["depth"] = 0
        acc["imports"] += time.perf_counter() - s
        if not state["patched"] and "numba.core.dispatcher" in sys.modules:
            state["patched"] = True
            _patch_numba()
        if not state.get("runner") and "cosim.run.runner" in sys.modules:
            state["runner"] = True      # as the run imports it (inside main, as the console script does)
            _patch_runner(sys.modules["cosim.run.runner"])

def _patch_runner(runner):
    write = runner.write_results

    def timed_write(*a, **k):
        s, imported = time.perf_counter(), acc["imports"]
        try:
            return write(*a, **k)
        finally:            # its lazy imports are counted once, as imports
            acc["writing"] += time.perf_counter() - s - (acc["imports"] - imported)

    runner.write_results = timed_write

_bs._find_and_load = _timed_find
import cosim.cli
out = sys.argv[1]

def report():           # at exit, as the console script ends (it may skip the interpreter's teardown)
    total = time.perf_counter() - T0
    _bs._find_and_load = _find
    import json
    with open(out + "/summary.json") as f:
        summary = json.load(f)
    print(json.dumps({"total": total, **acc, "loop": summary["wall_s"], "kernels": kernels, "misses": misses,
                      "modules": len(sys.modules)}), file=sys.__stderr__)
    print("PROBE_END", file=sys.__stderr__, flush=True)

import atexit
atexit.register(report)
sys.argv[1:] = ["run", "--out", out, *sys.argv[2:]]
sys.exit(cosim.cli.main())
"""


#: ``python -c LOADER module name``: numba's runtime set up, then the time to load every cached signature of
#: the kernel ``module.name`` (one JSON line: seconds, signatures, bytes of machine code files).
LOADER = r"""
import json, sys, time, importlib
from pathlib import Path
import lbkan_fmu.jit
from numba.core.registry import cpu_target
from numba.core.runtime import rtsys
rtsys.initialize(cpu_target.target_context)
d = getattr(importlib.import_module(sys.argv[1]), sys.argv[2])
cache = d._cache._cache_file
index = cache._load_index()
start = time.perf_counter()
for key in index:
    d.compile(key[0])
took = time.perf_counter() - start
size = sum(p.stat().st_size for p in Path(cache._cache_path).glob(cache._index_name[:-4] + ".*.nbc"))
print(json.dumps({"s": took, "sigs": len(index), "bytes": size, "misses": sum(d.stats.cache_misses.values())}))
"""

#: ``python -c FLOOR``: what every run whose loop is numba's pays before its first kernel loads (and the
#: interpreter's start; ended as the CLI ends, without the teardown).
FLOOR = r"""
import os, numpy, lbkan_fmu.jit
from numba.core.registry import cpu_target
from numba.core.runtime import rtsys
rtsys.initialize(cpu_target.target_context)     # what a load sets up (lbkan_fmu.numba_load)
os._exit(0)         # as the console script ends (cosim.cli.process.exit_now): no teardown of numba's modules
"""

#: The fused loop and kernels linked into its machine code (each also has its own cache entry, loaded when it is
#: called from Python): lb_step holds the networks' kernels, fused_loop lb_step and the plant's.
LOOP_PIECES = [("cosim.loop.fused", "fused_loop"), ("lbkan_fmu.lyapunov", "lb_step")] + [
    (f"lbkan_fmu.networks.{m}_kernels", f"{m}_{f}") for m, f in (("kan", "forward"), ("kan", "backward"),
                                                               ("kan", "add_vjp"), ("kan", "track_ranges"),
                                                               ("dnn", "forward"), ("dnn", "vjp"),
                                                               ("lstm", "forward"), ("lstm", "vjp"),
                                                               ("lstm", "commit"))] + [
    ("lbkan_fmu.law", "rescale_to_ball")]


def load_times(reps: int) -> list[tuple[str, float, int, int]]:
    """``(name, median s, signatures, bytes)``: loading each of :data:`LOOP_PIECES` alone, in fresh processes."""
    rows = []
    for module, name in LOOP_PIECES:
        runs = []
        for _ in range(reps):
            proc = subprocess.run([sys.executable, "-c", LOADER, module, name], capture_output=True, text=True,
                                  env=CHILD_ENV)
            if proc.returncode != 0:
                raise SystemExit(f"loading {module}.{name} failed:\n{proc.stderr}")
            runs.append(json.loads(proc.stdout.splitlines()[-1]))
        if any(r["misses"] for r in runs) or not runs[0]["sigs"]:
            rows.append((name, float("nan"), runs[0]["sigs"], runs[0]["bytes"]))    # not cached (yet)
            continue
        rows.append((name, statistics.median(r["s"] for r in runs), runs[0]["sigs"], runs[0]["bytes"]))
    return rows


#: The children's environment (:func:`set_bytecode`): by default the parent's without ``PYTHONDONTWRITEBYTECODE``.
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def set_bytecode(cached: bool) -> None:
    """Children with Python's bytecode cache (a warm installation's state) or, ``cached`` false, without."""
    CHILD_ENV.pop("PYTHONDONTWRITEBYTECODE", None)
    if not cached:
        CHILD_ENV["PYTHONDONTWRITEBYTECODE"] = "1"


#: The calibration figure of this VM when quiet (ms).
QUIET_MS = 120.0


def calibration_ms() -> float:
    """``python -m timeit "sum(range(10**7))"``: the best of 5, in ms (:data:`QUIET_MS` on this VM when quiet)."""
    text = subprocess.run([sys.executable, "-m", "timeit", "-n", "1", "-r", "5", "sum(range(10**7))"],
                          check=True, capture_output=True, text=True).stdout
    value, unit = re.search(r"best of \d+: ([\d.]+) (\w+)", text).groups()
    return float(value) * {"sec": 1e3, "msec": 1.0, "usec": 1e-3, "nsec": 1e-6}[unit]


def _wall(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=CHILD_ENV)
    return time.perf_counter() - start


def script() -> str | None:
    """The installed ``lbkan-fmu`` console script (the one of ``sys.executable``'s environment first)."""
    here = Path(sys.executable).parent / "lbkan-fmu"
    return str(here) if here.is_file() else shutil.which("lbkan-fmu")


def cli_wall_s(reps: int, extra: tuple[str, ...] = (), cmd: list[str] | None = None) -> float:
    """Median wall time of ``lbkan-fmu run`` (``cmd``, default ``python -m cosim.cli``) in fresh processes.

    The first run warms numba's cache and is not counted; each run writes into a new temporary folder.
    """
    cmd = cmd or [sys.executable, "-m", "cosim.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        _wall([*cmd, "run", "--out", f"{tmp}/warm", *extra])
        return statistics.median(_wall([*cmd, "run", "--out", f"{tmp}/{i}", *extra]) for i in range(reps))


def paired_walls(other: str, pairs: int, extra: tuple[str, ...], other_cache: str | None) -> dict[str, list[float]]:
    """Walls of ``python -m cosim.cli run`` in fresh processes, the ``other`` tree's and this one's alternated
    run by run (``pairs`` of each, after one warm-up each), so that a machine slowing down from minute to
    minute slows both alike.  Each tree runs with ``PYTHONPATH`` set to it, from a temporary folder (the
    current folder would shadow it), and its own numba cache: this process's ``LBKAN_FMU_CACHE_DIR`` for
    this tree, ``other_cache`` for the other."""
    here = str(Path(__file__).resolve().parents[1])
    envs = {}
    for name, tree, cache in (("old", other, other_cache), ("new", here, os.environ.get("LBKAN_FMU_CACHE_DIR"))):
        envs[name] = dict(CHILD_ENV, PYTHONPATH=str(Path(tree).resolve()))
        if cache:
            envs[name]["LBKAN_FMU_CACHE_DIR"] = cache
    walls: dict[str, list[float]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(-1, pairs):
            for name, env in envs.items():
                start = time.perf_counter()
                subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--out", f"{tmp}/{name}{i}", *extra], cwd=tmp,
                               env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                if i >= 0:
                    walls[name].append(time.perf_counter() - start)
    return walls


def probe(out: str, extra: tuple[str, ...]) -> dict:
    """One instrumented run (:data:`PROBE`) in a fresh process: its split, and its own wall time."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PROBE, out, *extra], capture_output=True, text=True, env=CHILD_ENV)
    wall = time.perf_counter() - start
    lines = proc.stderr.splitlines()
    if proc.returncode != 0 or not lines or not lines[-1].startswith("PROBE_END"):
        raise SystemExit(f"the probe failed (exit {proc.returncode}):\n{proc.stderr}")
    split = json.loads(lines[-2])
    split["wall"] = wall
    return split


def module_groups(reps: int, extra: tuple[str, ...]) -> list[tuple[str, int, float]]:
    """``(top-level package, modules, median ms)``: what ``run`` imports, from ``python -X importtime``.

    The time is each module's own (``self``) import time summed over the
    package, median over ``reps`` runs; numba's lazy imports during its
    target set-up count here too, so the groups add up to more than the
    split's ``imports``.
    """
    runs = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as out:
            proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "cosim.cli", "run", "--out", out,
                                   *extra], capture_output=True, text=True, env=CHILD_ENV)
        if proc.returncode != 0:
            raise SystemExit(f"the run failed (exit {proc.returncode}):\n{proc.stderr}")
        groups: dict[str, list] = {}
        for line in proc.stderr.splitlines():
            m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s+(\S+)", line)
            if m:
                g = groups.setdefault(m.group(2).split(".")[0], [0, 0.0])
                g[0] += 1
                g[1] += int(m.group(1)) / 1e3
        runs.append(groups)
    names = set().union(*runs)
    rows = [(n, max(r.get(n, [0])[0] for r in runs), statistics.median(r.get(n, [0, 0.0])[1] for r in runs))
            for n in names]
    return sorted(rows, key=lambda r: -r[2])


def split_medians(reps: int, extra: tuple[str, ...]) -> tuple[dict, list, list]:
    """The median of each item over ``reps`` probes, the kernels loaded and any cache misses."""
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        probe(f"{tmp}/warm", extra)
        for i in range(reps):
            runs.append(probe(f"{tmp}/{i}", extra))
            shutil.rmtree(f"{tmp}/{i}")
    interp = statistics.median(_wall([sys.executable, "-c", "pass"]) for _ in range(reps))
    items = {}
    for r in runs:
        r["imports_only"] = r["imports"]
        r["rest"] = r["total"] - r["imports"] - r["load"] - r["loop"] - r["writing"]
        r["exit"] = r["wall"] - r["total"] - interp
    for key in ("imports", "load", "runtime_init", "target_init", "loop", "writing", "rest", "exit", "total", "wall",
                "modules", "gc", "gc_n"):
        items[key] = statistics.median(r[key] for r in runs)
    items["interpreter"] = interp
    misses = sorted({m for r in runs for m in r["misses"]})
    return items, runs[-1]["kernels"], misses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--duration", type=float, default=None, help="run duration (default: the scenario's, 100 s)")
    ap.add_argument("--loads", action="store_true",
                    help="instead: the time to load the fused loop's machine code against each piece's alone")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="children without Python's bytecode cache (PYTHONDONTWRITEBYTECODE=1)")
    ap.add_argument("--floor", action="store_true",
                    help="instead: the wall time of a process that only imports numpy and numba and sets up "
                         "numba's target (what any run whose loop is numba's pays)")
    ap.add_argument("--modules", action="store_true",
                    help="instead: the modules the run imports, by top-level package, with their import time")
    ap.add_argument("--other", default="",
                    help="instead: this tree's run against the tree OTHER's (a git worktree), alternated run by run")
    ap.add_argument("--pairs", type=int, default=15, help="with --other: the runs of each tree")
    ap.add_argument("--other-cache", default=None, help="with --other: the other tree's LBKAN_FMU_CACHE_DIR")
    args = ap.parse_args()
    set_bytecode(not args.no_bytecode)
    if args.other:
        extra = () if args.duration is None else ("--duration", f"{args.duration:g}")
        calib = calibration_ms()
        w = paired_walls(args.other, args.pairs, extra, args.other_cache)
        calib_after = calibration_ms()
        mo, mn = statistics.median(w["old"]), statistics.median(w["new"])
        pair = statistics.median(n / o for o, n in zip(w["old"], w["new"]))
        print(f"python -m cosim.cli run{' ' + ' '.join(extra) if extra else ''} (paper scenario), warm caches, "
              f"{args.pairs} runs of each tree alternated run by run; calibration {calib:.0f} ms before, "
              f"{calib_after:.0f} ms after")
        print(f"  old ({args.other}): median {mo:.3f} s, quartiles {statistics.quantiles(w['old'])[0]:.3f}-"
              f"{statistics.quantiles(w['old'])[2]:.3f} s")
        print(f"  new: median {mn:.3f} s, quartiles {statistics.quantiles(w['new'])[0]:.3f}-"
              f"{statistics.quantiles(w['new'])[2]:.3f} s")
        print(f"  new / old: {mn / mo:.3f} (medians), {pair:.3f} (median of the pairs' ratios)")
        return
    if args.floor:
        print(f"calibration  python -m timeit 'sum(range(10**7))': {calibration_ms():.0f} ms")
        floor = statistics.median(_wall([sys.executable, "-c", FLOOR]) for _ in range(args.reps))
        print(f"numba's floor (a process that imports numpy and numba as the project does and sets up numba's "
              f"memory runtime, as a load does, nothing else; median of {args.reps}): {floor:.3f} s")
        return
    if args.modules:
        extra = () if args.duration is None else ("--duration", f"{args.duration:g}")
        subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--out", tempfile.mkdtemp(), *extra],
                       capture_output=True, env=CHILD_ENV)          # warms the caches
        print(f"calibration  python -m timeit 'sum(range(10**7))': {calibration_ms():.0f} ms")
        rows = module_groups(args.reps, extra)
        print(f"modules lbkan-fmu run imports, by top-level package (own import time, medians of {args.reps}):")
        for name, count, ms in rows[:20]:
            print(f"  {name:32s} {count:4d} modules {ms:7.1f} ms")
        rest = rows[20:]
        print(f"  {'(the other ' + str(len(rest)) + ')':32s} {sum(r[1] for r in rest):4d} modules "
              f"{sum(r[2] for r in rest):7.1f} ms")
        print(f"  {'all':32s} {sum(r[1] for r in rows):4d} modules {sum(r[2] for r in rows):7.1f} ms")
        return
    if args.loads:
        print(f"calibration  python -m timeit 'sum(range(10**7))': {calibration_ms():.0f} ms")
        print(f"loading cached machine code in a fresh process, numba's target set up first "
              f"(medians of {args.reps}):")
        rows = load_times(args.reps)
        for name, took, sigs, size in rows:
            print(f"  {name:18s} {took * 1e3:7.1f} ms  {sigs} signature(s), {size / 1024:6.0f} KiB of machine code")
        import numpy as np

        ok = [r for r in rows if r[1] == r[1]]
        slope, fixed = np.polyfit([r[3] / 1024 for r in ok], [r[1] * 1e3 for r in ok], 1)
        print(f"  least squares: a load costs {fixed:.1f} ms + {slope * 1e3:.0f} us per KiB: each function "
              f"loaded on its own pays the fixed part, one entry point with everything linked in pays it once")
        return
    extra = () if args.duration is None else ("--duration", f"{args.duration:g}")
    calib = calibration_ms()
    s, kernels, misses = split_medians(args.reps, extra)
    py_m = cli_wall_s(args.reps, extra)
    exe = script()
    installed = cli_wall_s(args.reps, extra, [exe]) if exe else None
    calib_after = calibration_ms()
    print(f"lbkan-fmu run{' ' + ' '.join(extra) if extra else ''} (paper scenario), warm cache, "
          f"medians of {args.reps} fresh processes, bytecode cache {'off' if args.no_bytecode else 'on'}")
    print(f"calibration  python -m timeit 'sum(range(10**7))': {calib:.0f} ms before, {calib_after:.0f} ms after "
          f"(~{QUIET_MS:.0f} ms on a quiet machine)")
    rows = [("interpreter", s["interpreter"], "python -c pass"),
            ("imports", s["imports"], f"{s['modules']:.0f} modules at the end"),
            ("loading compiled code", s["load"], f"of which numba's runtime set-up {s['runtime_init']:.3f} s, "
                                                 f"its compiler set-up {s['target_init']:.3f} s; "
                                                 f"kernels loaded: {', '.join(kernels) or 'none'}"),
            ("loop", s["loop"], "summary.json wall_s"),
            ("writing", s["writing"], "write_results"),
            ("rest", s["rest"], "scenario, objects, printing"),
            ("exit", s["exit"], "teardown beyond a bare interpreter's")]
    for name, value, note in rows:
        print(f"  {name:22s} {value:6.3f} s   {note}")
    print(f"  {'sum':22s} {sum(v for _, v, _ in rows):6.3f} s   (instrumented process: {s['wall']:.3f} s wall)")
    print(f"  of all these, the cyclic garbage collector: {s['gc']:.3f} s in {s['gc_n']:.0f} collections "
          f"(cosim.cli.process.collector_paused where the tree has it)")
    scale = QUIET_MS / ((calib + calib_after) / 2)
    print(f"  scaled to a quiet machine (x {QUIET_MS:.0f} ms / mean calibration, a rough guide only): "
          f"{sum(v for _, v, _ in rows) * scale:.2f} s")
    print(f"total wall   python -m cosim.cli run : {py_m:.3f} s")
    if installed is not None:
        print(f"total wall   {exe} run : {installed:.3f} s")
    if misses:
        print(f"WARNING: cache misses (compiled, not loaded) in measured runs: {', '.join(misses)}")


if __name__ == "__main__":
    main()
