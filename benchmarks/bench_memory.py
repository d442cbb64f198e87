"""Peak memory of a long run: the time series streams to disk, so the peak does not grow with the duration.

Runs ``lbkan-fmu run --duration D --decimate N`` in a fresh process (the JIT
cache warmed first by a short run) and prints the child's peak resident set
size (``wait4``'s ``ru_maxrss``), the time series it wrote and the wall time.
The default, ``--duration 10000 --decimate 1``, keeps all 10^7 samples:
about 2.1 GB of time series, which a run kept in memory would hold at once.

Usage: ``python benchmarks/bench_memory.py [--duration 10000] [--decimate 1]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def peak_rss_mb(args: list[str]) -> tuple[float, float, int]:
    """``(peak RSS in MB, wall s, exit code)`` of ``python -m cosim.cli *args``."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_maxrss / 1024, time.perf_counter() - start, proc.returncode     # ru_maxrss: KiB on Linux


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10000.0)
    ap.add_argument("--decimate", type=int, default=1)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        short, _, _ = peak_rss_mb(["run", "--duration", "10", "--decimate", str(a.decimate), "--out", f"{tmp}/warm"])
        out = Path(tmp) / "long"
        rss, wall, code = peak_rss_mb(["run", "--duration", f"{a.duration:g}", "--decimate", str(a.decimate),
                                       "--out", str(out)])
        written = sum(f.stat().st_size for f in out.iterdir() if f.is_file()) / 1e6
    print(f"lbkan-fmu run --duration {a.duration:g} --decimate {a.decimate}: exit {code}, peak RSS {rss:.0f} MB "
          f"(a 10-s run: {short:.0f} MB), {written:.0f} MB written, {wall:.1f} s")


if __name__ == "__main__":
    main()
