"""The generic FMU loop's per-step input write, ``FMUPlant.ports.apply_u``: the plain Float64 path against the
converter loop it replaced, in one process.

For the project's ``four_state`` FMU (FMI 2.0, model exchange: the plant whose
generic step calls ``apply_u`` each step; four Float64 inputs) prints the µs
per call of

(a) ``plant.ports.apply_u(t, u)``: one Float64 selection in order, so the
    buffer is ``u`` (``view[:] = u``, the set call, the status test);
(b) the loop every plant took before (issue 30): zip the writes with their
    converters (all None here), ``view[idx] = u[pos]``, the call, the test;

batches of ``--calls`` calls alternated ``--reps`` times (so the machine's
load hits both alike), the minimum and the median of each, and the ratio of
the medians b / a.

Usage: ``PYTHONPATH=. python benchmarks/bench_apply_u.py [--reps 21] [--calls 5000]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.run.build import setup
from fmus import build_all

_TEXT = ('[run]\nduration = 1.0\n[plant]\nkind = "fmu"\nfmu = "{fmu}"\ninterface = "me"\n'
         'inputs = ["u1", "u2", "u3", "u4"]\nstates = ["x1", "x2", "x3", "x4"]\n')


def zipped(writes, on_status):
    """The converter loop every FMU plant's ``apply_u`` was before the plain Float64 path (converters None)."""
    convs = [None] * len(writes)

    def apply_u(t, u):
        for (call, fname, view, idx, pos), conv in zip(writes, convs):
            view[idx] = u[pos] if conv is None else conv(u[pos], t)
            s = call()
            if s:
                on_status(s, fname, t)
    return apply_u


def measure(fmu: Path, tmp: Path, calls: int, reps: int) -> dict[str, list[float]]:
    path = tmp / "me.toml"
    path.write_text(_TEXT.format(fmu=fmu))
    s = setup(sc.load(path), 0)
    plant = s.plant
    try:
        plant.reset(s.x0)
        ports = plant.ports
        runs = {"plain": ports.apply_u, "zipped": zipped(ports.writes, plant.on_status)}
        u = np.full(4, 0.01)
        out: dict[str, list[float]] = {k: [] for k in runs}
        for rep in range(reps + 1):           # the first repetition warms up
            for key, apply_u in runs.items():
                start = time.perf_counter()
                for k in range(calls):
                    apply_u(k * 1e-3, u)
                if rep:
                    out[key].append((time.perf_counter() - start) / calls * 1e6)
        return out
    finally:
        plant.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=21)
    ap.add_argument("--calls", type=int, default=5_000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-apply-u-") as tmp:
        fmu = build_all(Path(tmp) / "fmus")["four_state_fmi2"]
        out = measure(fmu, Path(tmp), args.calls, args.reps)
    med = {k: statistics.median(v) for k, v in out.items()}
    print(f"four_state FMI 2.0 ME, 4 Float64 inputs; {args.reps} alternated batches of {args.calls} calls (µs/call)")
    print(f"  (a) apply_u, plain Float64 path : min {min(out['plain']):6.3f}  median {med['plain']:6.3f}")
    print(f"  (b) converter loop (before)     : min {min(out['zipped']):6.3f}  median {med['zipped']:6.3f}")
    print(f"  ratio of medians b / a          : {med['zipped'] / med['plain']:6.2f}")


if __name__ == "__main__":
    main()
