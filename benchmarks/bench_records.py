"""What passing a record instead of the flat argument list costs the kernels with more than 12 parameters.

Issue 30 asks for records passed to kernels as records, and for every
numba-compiled function with more than 12 parameters to be listed with the
measured cost of passing a record instead (``docs/design/loops.md``, "Kernels
with more than 12 parameters").  For each kernel measured here the script
compiles a twin that takes the flat arguments as one record (a tuple, built
once by the caller, as a ``KernelState`` is) and unpacks it on entry — the
kernel's own body inlined into it (``inline="always"``, the same numba
flags), so the twin differs from the kernel only in how its arguments
arrive — and calls both from identical compiled loops:

* ``lb_step`` (16 parameters) and ``lb_step_actuated`` (20), their real
  bodies, on the paper scenario's Lb-KAN (θ̂ scaled into the ball, the
  fused step's usual path; for the actuated one a diagonal map with limits);
* a call of 17 and one of 15 array/scalar arguments with a body that reads
  one element of each (``fused._steps`` and ``fmu_loop._steps`` take 17 and 16
  and are called once per chunk of steps; ``read_reals_at``, 15, is an
  inline kernel, inlined where it is called): what the call itself costs.

Prints instructions per call from callgrind (``--callgrind 1``: the load of
the machine does not change them; 3000 calls minus 1000, over 2000) or ns per
call (default; median of ``--reps`` interleaved timings, wall time).

Usage: ``python benchmarks/bench_records.py [--callgrind 0] [--reps 7] [--calls 100000]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

import callgrind

from cosim.config import scenario as sc
from cosim.run.build import setup
from lbkan_fmu.actuation import ActuationParams, MAP_DIAG
from lbkan_fmu.lyapunov import lb_step, lb_step_actuated, unpack
from lbkan_fmu.networks.kan_kernels import kan_forward

_twin = dict(error_model="numpy", _nrt=False, inline="always")
_lb_step_body = njit(**_twin)(lb_step.py_func)
_lb_step_actuated_body = njit(**_twin)(lb_step_actuated.py_func)
step = njit(cache=True, error_model="numpy", _nrt=False)


@step
def lb_step_record(args):
    """:func:`lb_step` taking its 16 arguments as one record."""
    return _lb_step_body(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
            args[11], args[12], args[13], args[14], args[15])


@step
def lb_step_actuated_record(args):
    """:func:`lb_step_actuated` taking its 20 arguments as one record."""
    return _lb_step_actuated_body(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
            args[11], args[12], args[13], args[14], args[15], args[16], args[17], args[18], args[19])


@njit(error_model="numpy", _nrt=False, inline="always")
def _body17(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, s):
    return (a0[0] + a1[0] + a2[0] + a3[0] + a4[0] + a5[0] + a6[0] + a7[0] + a8[0] + a9[0] + a10[0] + a11[0]
            + a12[0] + a13[0] + a14[0] + a15[0] + s)


@njit(error_model="numpy", _nrt=False, inline="always")
def _body15(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, s):
    return (a0[0] + a1[0] + a2[0] + a3[0] + a4[0] + a5[0] + a6[0] + a7[0] + a8[0] + a9[0] + a10[0] + a11[0]
            + a12[0] + a13[0] + s)


@step
def call17(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, s):
    """A call of 17 arguments (16 arrays and a float), its body one read of each."""
    return _body17(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, s)


@step
def call17_record(args):
    return _body17(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
            args[11], args[12], args[13], args[14], args[15], args[16])


@step
def call15(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, s):
    return _body15(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, s)


@step
def call15_record(args):
    return _body15(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
            args[11], args[12], args[13], args[14])


# The compiled loops around each: the state moves, so no call can be hoisted.
@njit(cache=True)
def _loop_lb_step(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        s += lb_step(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
                args[11], args[12], args[13], args[14], args[15])
    return s


@njit(cache=True)
def _loop_lb_step_record(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        s += lb_step_record(args)
    return s


@njit(cache=True)
def _loop_actuated(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        s += lb_step_actuated(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
                args[11], args[12], args[13], args[14], args[15], args[16], args[17], args[18], args[19])
    return s


@njit(cache=True)
def _loop_actuated_record(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        s += lb_step_actuated_record(args)
    return s


@njit(cache=True)
def _loop17(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 1e-6 * (k % 7)
        s += call17(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
                args[11], args[12], args[13], args[14], args[15], args[16])
    return s


@njit(cache=True)
def _loop17_record(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 1e-6 * (k % 7)
        s += call17_record(args)
    return s


@njit(cache=True)
def _loop15(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 1e-6 * (k % 7)
        s += call15(args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8], args[9], args[10],
                args[11], args[12], args[13], args[14])
    return s


@njit(cache=True)
def _loop15_record(n, x, args):
    s = 0.0
    for k in range(n):
        x[0] = 1e-6 * (k % 7)
        s += call15_record(args)
    return s


def jobs():
    """``{name: run(n)}``, flat and record in turn, on the paper scenario's Lb-KAN."""
    s = setup(sc.Scenario(), 0)
    ctrl = s.controller
    ctrl.reset()
    kind, theta, state, ip, fp, work, g, gains, ranges = unpack(ctrl.kernel_arrays())
    theta *= 0.1
    x = np.array([0.3, -0.2, 0.5, 0.1])
    xd, xd_dot, phi, u, v = (np.zeros(4) for _ in range(5))
    e = np.array([0.1, -0.2, 0.05, 0.3])
    kan_forward(x, theta, ip, fp, work, phi)
    plain = (kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, 1e-3, u, phi, ranges)
    act = ActuationParams(MAP_DIAG, np.ones(4), np.zeros(4), np.zeros((0, 0)), np.full(4, -50.0),
                          np.full(4, 50.0), False)
    clipped, counts = np.zeros(4, dtype=np.bool_), np.zeros(4, dtype=np.int64)
    actuated = (kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, 1e-3, v, phi, ranges, act, u,
                clipped, counts)
    arrays = [np.ones(3) for _ in range(16)]
    a17, a15 = (*arrays, 0.5), (*arrays[:14], 0.5)
    y = arrays[0]
    return {
        "lb_step, flat (16)": lambda n: _loop_lb_step(n, x, plain),
        "lb_step, record": lambda n: _loop_lb_step_record(n, x, plain),
        "lb_step_actuated, flat (20)": lambda n: _loop_actuated(n, x, actuated),
        "lb_step_actuated, record": lambda n: _loop_actuated_record(n, x, actuated),
        "a call of 17 arguments, flat": lambda n: _loop17(n, y, a17),
        "a call of 17 arguments, record": lambda n: _loop17_record(n, y, a17),
        "a call of 15 arguments, flat": lambda n: _loop15(n, y, a15),
        "a call of 15 arguments, record": lambda n: _loop15_record(n, y, a15),
    }


def timed(reps: int, calls: int) -> None:
    runs = jobs()
    ns = {name: [] for name in runs}
    for run in runs.values():
        run(10)
    for _ in range(reps):
        for name, run in runs.items():
            start = time.perf_counter()
            run(calls)
            ns[name].append((time.perf_counter() - start) / calls * 1e9)
    print(f"ns per call, median of {reps} interleaved timings of {calls} calls (wall time):")
    for name, v in ns.items():
        print(f"  {name:34s} {statistics.median(v):9.1f}")


def counted() -> None:
    callgrind.report(callgrind.count(__file__, jobs()), 34)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--callgrind", type=int, default=0)
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        callgrind.count_child(jobs())
    elif args.callgrind:
        counted()
    else:
        timed(args.reps, args.calls)


if __name__ == "__main__":
    main()
