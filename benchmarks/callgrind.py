"""Instructions per call under callgrind, the one harness of the benchmark scripts that count.

A script hands over its jobs, ``{name: run(n)}`` (``run(n)`` makes ``n`` calls of what is measured).
:func:`count` runs every job once natively (to compile into the JIT cache outside valgrind), then
runs the script again as a child under ``valgrind --tool=callgrind --instr-atstart=no`` with
``--child 1`` (and the script's ``child_args``); the child calls :func:`count_child`, which
instruments each job alone around ``small`` and ``large`` calls (``callgrind_control -i on/off``) and
dumps one part per run.  The difference of the two parts over ``large − small`` calls cancels what a
call of ``run`` costs once (its set-up), so the figure is per call and the machine's load does not
change it.  ``PYTHONHASHSEED=0`` in the child keeps the set-up's Python the same from run to run, and
one BLAS thread (``OPENBLAS_NUM_THREADS=1``, ``OMP_NUM_THREADS=1``) keeps idle BLAS threads out of
the count: after a call into BLAS (a design's ``scipy.linalg``, ``np.dot`` in the Recorder) OpenBLAS's
threads spin for a while, callgrind counts their instructions in whichever part they fall, and the
difference of two parts need not cancel them (``blas_thread_server`` took 1.5 million instructions of
each part of a run of MRAC's 2000 and 12 000 steps).

The scripts run as ``python benchmarks/bench_*.py``, so this folder is on ``sys.path`` and they
import it as ``import callgrind``.  Used by bench_kernels.py, bench_records.py, bench_rivals.py and bench_step2.py.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable

Jobs = dict[str, Callable[[int], object]]

#: The environment of a counted child: one BLAS thread (the module docstring says why).
ONE_BLAS_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}

#: Calls of each job in the two instrumented runs (their difference is what is divided).
SMALL, LARGE = 1000, 3000


#: What numba's cache key holds of the CPU, as numba sees it under valgrind (:func:`valgrind_cpu`).
_CPU_KEY = ("from numba.core import codegen; t = codegen.JITCPUCodegen('cpu').magic_tuple(); "
            "print(t[1]); print(t[2])")


def valgrind_cpu() -> dict[str, str]:
    """``{"NUMBA_CPU_NAME": …, "NUMBA_CPU_FEATURES": …}``: the CPU valgrind shows a program (a Haswell
    without some of the host's features, e.g. ``znver3`` → ``haswell``).

    numba keys its disk cache on the CPU name and features, so a kernel compiled natively is not
    found under valgrind and compiles there again, at valgrind's pace (tens of minutes for the
    compiled loops).  A native run with this environment compiles the very code valgrind's CPU gets
    and caches it under valgrind's key: the counted child then loads it.  One ``valgrind --tool=none``
    run (~1 min).
    """
    p = subprocess.run(["valgrind", "--tool=none", "-q", sys.executable, "-c", _CPU_KEY], capture_output=True,
                       text=True)
    lines = p.stdout.split()
    if p.returncode or len(lines) != 2:
        sys.exit(f"callgrind: reading numba's CPU under valgrind failed (exit {p.returncode}): {p.stderr[-300:]}")
    return {"NUMBA_CPU_NAME": lines[0], "NUMBA_CPU_FEATURES": lines[1]}


def count_child(runs: Jobs, small: int = SMALL, large: int = LARGE) -> None:
    """Under callgrind: each job's ``small`` and ``large`` calls, instrumented alone, one dump each."""
    pid = str(os.getpid())
    ctl = lambda *a: subprocess.run(["callgrind_control", *a, pid], check=True, capture_output=True)
    for i, run in enumerate(runs.values()):
        run(10)
        for n in (small, large):
            ctl("-z")
            ctl("-i", "on")
            run(n)
            ctl("-i", "off")
            ctl("-d", f"job{i}:{n}")


def count(script: str, runs: Jobs, child_args=(), small: int = SMALL, large: int = LARGE,
          env: dict | None = None, warm: bool = True) -> dict[str, float]:
    """``{name: instructions per call}`` of ``runs``, counted in a callgrind child of ``script``.

    ``warm=False``: the caller has compiled the jobs already (in another tree's process, with its
    ``PYTHONPATH`` in ``env``); only the names of ``runs`` are used.

    Exits with a one-line message naming ``script`` when valgrind or callgrind_control is not on PATH
    or the child fails.
    """
    name = Path(script).stem
    if not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        sys.exit(f"{name}: --callgrind 1 needs valgrind and callgrind_control on PATH")
    for run in runs.values() if warm else ():        # compile (into the cache) outside valgrind
        run(10)
    child_env = {**(os.environ if env is None else env), "PYTHONHASHSEED": "0", **ONE_BLAS_THREAD}
    with tempfile.TemporaryDirectory(prefix=f"{name}_") as tmp:
        out = Path(tmp) / "cg.out"
        p = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}",
                            sys.executable, script, "--child", "1", *child_args], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True, env=child_env)
        if p.returncode:
            sys.exit(f"{name}: the callgrind run failed (exit {p.returncode}): {p.stderr[-300:]}")
        totals = {}
        for part in Path(tmp).glob("cg.out.*"):
            lines = part.read_text().splitlines()
            trigger = next(line for line in lines if line.startswith("desc: Trigger:")).split()[-1]
            totals[trigger] = int(next(line for line in lines if line.startswith("totals:")).split()[1])
    return {job: (totals[f"job{i}:{large}"] - totals[f"job{i}:{small}"]) / (large - small)
            for i, job in enumerate(runs)}


def report(counts: dict[str, float], width: int, small: int = SMALL, large: int = LARGE) -> None:
    """Print ``counts`` one a line under the heading every counting script prints."""
    print(f"instructions per call (callgrind, {large} calls minus {small}, over {large - small}):")
    for job, per_call in counts.items():
        print(f"  {job:{width}s} {per_call:9,.0f}")
