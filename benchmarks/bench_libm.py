"""The C math functions of the kernels: numba's helper stub against the C library's current symbol.

numba binds ``exp``, ``sin``, ``cos``, ``tanh`` … to stubs in its helper library,
which forward to the C library as linked at numba's build (glibc 2.17
symbol versions: ``exp`` is the compatibility wrapper ``exp@GLIBC_2.2.5``);
``lbkan_fmu.jit`` rebinds the four the kernels use to the symbols the dynamic
linker gives today (:data:`lbkan_fmu.jit.LIBM_DIRECT`).  This script calls
each function both ways from one compiled loop (through function pointers,
so the loops are alike), alternating, and prints ns per call, the ratio,
and whether the two give the same doubles.  The arguments are those a step
sees: the plant's states and the KAN's activations (|x| ≤ 10).

Usage: ``python benchmarks/bench_libm.py [--reps 9] [--n 200000]``
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time

import numpy as np
from numba import _helperlib, njit

from lbkan_fmu.jit import LIBM_DIRECT

_UNARY = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double)


def _loop(fn):
    """A compiled ``out[i] = fn(xs[i])`` over ``xs`` through the function pointer ``fn``."""
    @njit
    def loop(xs, out):
        for i in range(xs.shape[0]):
            out[i] = fn(xs[i])
    return loop


def _ns(loop, xs, out) -> float:
    start = time.perf_counter()
    loop(xs, out)
    return (time.perf_counter() - start) / xs.size * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--n", type=int, default=200_000, help="calls per timing")
    args = ap.parse_args()
    xs = np.random.default_rng(0).uniform(-10.0, 10.0, args.n)
    libc = ctypes.CDLL(None)
    print(f"{args.n} calls per timing, {args.reps} alternating timings, median ns per call:")
    for name in LIBM_DIRECT:
        stub = _loop(_UNARY(_helperlib.c_helpers[name]))
        direct = _loop(_UNARY(ctypes.cast(getattr(libc, name), ctypes.c_void_p).value))
        a, b = np.empty_like(xs), np.empty_like(xs)
        stub(xs[:8], a[:8])
        direct(xs[:8], b[:8])                 # compile both before timing
        ts, td = [], []
        for _ in range(args.reps):
            ts.append(_ns(stub, xs, a))
            td.append(_ns(direct, xs, b))
        ms, md = statistics.median(ts), statistics.median(td)
        print(f"  {name:5s} numba's stub {ms:6.2f}  direct {md:6.2f}  direct/stub {md / ms:.3f}  "
              f"same doubles: {np.array_equal(a, b)}")


if __name__ == "__main__":
    main()
