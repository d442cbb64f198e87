"""Instruction counts of compiled loops under callgrind, for a benchmark script's ``--callgrind 1``.

The script runs itself (``script --child``) under ``valgrind --tool=callgrind`` with instrumentation
off; the child calls :func:`count_child` with its jobs (``run(n)``: n more calls or steps), which
switches instrumentation on around 1000 and 3000 calls of each; :func:`counted` returns the
instructions per call, the difference over 2000 calls (the set-up cancels).  The machine's load does
not change the counts.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def count_child(runs: list) -> None:
    """In the child under callgrind: each job's 1000 and 3000 calls, instrumented alone, one dump each."""
    pid = str(os.getpid())
    ctl = lambda *a: subprocess.run(["callgrind_control", *a, pid], check=True, capture_output=True)
    for i, run in enumerate(runs):
        run(10)
        for n in (1000, 3000):
            ctl("-z")
            ctl("-i", "on")
            run(n)
            ctl("-i", "off")
            ctl("-d", f"job{i}:{n}")


def counted(script: str, n_jobs: int) -> list[float]:
    """Instructions per call of each of the ``n_jobs`` jobs of ``script --child``; exits with a line on failure."""
    name = Path(script).stem
    if not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        sys.exit(f"{name}: --callgrind 1 needs valgrind and callgrind_control on PATH")
    with tempfile.TemporaryDirectory(prefix=f"{name}_") as tmp:
        out = Path(tmp) / "cg.out"
        p = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}",
                            sys.executable, script, "--child"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
        if p.returncode:
            sys.exit(f"{name}: the callgrind run failed (exit {p.returncode}): {p.stderr[-300:]}")
        totals = {}
        for part in Path(tmp).glob("cg.out.*"):
            lines = part.read_text().splitlines()
            trigger = next(line for line in lines if line.startswith("desc: Trigger:")).split()[-1]
            totals[trigger] = int(next(line for line in lines if line.startswith("totals:")).split()[1])
    return [(totals[f"job{i}:3000"] - totals[f"job{i}:1000"]) / 2000 for i in range(n_jobs)]
