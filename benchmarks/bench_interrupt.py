"""Time from SIGINT / SIGTERM to the exit of ``lbkan-fmu run`` (promised: at most 1 s).

Starts ``lbkan-fmu run --duration 1e5`` (10^8 steps, hours), waits until its
first chunk of samples is on disk (after the JIT compile or cache load), lets
it run ``--after`` seconds, sends the signal and prints the time until the
process exited — having written ``summary.json`` (status ``interrupted``)
and the samples so far — with its exit code (130).

Usage: ``python benchmarks/bench_interrupt.py [--reps 3] [--after 2]``
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one(out: Path, sig: signal.Signals, after: float) -> tuple[float, int, dict]:
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "--duration", "1e5", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    part = out / ".parts" / "timeseries.npz.t"
    while not (part.is_file() and part.stat().st_size > 0):
        if proc.poll() is not None:
            raise SystemExit(f"the run ended early: {proc.stderr.read().decode()}")
        time.sleep(0.01)
    time.sleep(after)
    start = time.perf_counter()
    proc.send_signal(sig)
    proc.wait()
    took = time.perf_counter() - start
    return took, proc.returncode, json.loads((out / "summary.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--after", type=float, default=2.0, help="seconds of running before the signal")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for sig in (signal.SIGINT, signal.SIGTERM):
            times = []
            for i in range(a.reps):
                took, code, summary = one(Path(tmp) / f"{sig.name}-{i}", sig, a.after)
                times.append(took)
            print(f"{sig.name}: signal to exit {statistics.median(times):.3f} s median, {max(times):.3f} s max "
                  f"over {a.reps} (exit {code}, status {summary['status']}, {summary['steps']:,} steps done)")


if __name__ == "__main__":
    main()
