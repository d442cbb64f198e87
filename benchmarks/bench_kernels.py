"""What each piece of the fused Lb-KAN step costs: the compiled kernels one by one, in compiled loops.

For the paper scenario's controller (Lb-KAN ``[4, 6, 4, 4]``, 576 parameters)
and plant, prints per call of each kernel: the reference, the KAN's forward
pass, its back-propagation with the update fused in (the step inside the
ball), the two sums over ``θ̂`` (``‖θ̂‖²`` and the rescale), the plant's drift,
its RK4 step (with the drift of ``x_k``) and the whole ``lb_step`` — each in
a compiled loop of its own, so that no Python runs between calls — and a
step of the Monte Carlo search's block of 48 candidates (the loop of
``init-search``, plant and cost included; a call is one step of all 48, so
per candidate-step divide by 48; ``--calls`` / 100 of them are timed).

* default: ns per call, the median of ``--reps`` interleaved timings of
  ``--calls`` calls (wall time: on a busy machine compare within one run);
* ``--callgrind 1``: instructions per call, which the machine's load does not
  change — the script runs itself under ``valgrind --tool=callgrind``,
  instrumented only around 1000 and 3000 calls of each kernel; the
  difference over 2000 calls cancels the set-up (a few minutes).

Another tree of the project (a ``git worktree``) runs with ``PYTHONPATH`` set to it.

Usage: ``python benchmarks/bench_kernels.py [--reps 7] [--calls 100000] [--callgrind 0]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

import callgrind

from cosim.config import scenario as sc
from cosim.loop.signals import sinusoid_into
from cosim.loop.search_lanes import kan_block_costs
from cosim.run.build import setup
from cosim.studies.init_search import draw_candidates, search_problem
from lbkan_fmu.law import dot, rescale_to_ball
from lbkan_fmu.lyapunov import lb_step, unpack
from lbkan_fmu.networks.kan_kernels import kan_forward

try:
    from lbkan_fmu.networks.kan_backprop import kan_backward_add
except ImportError:         # a tree before the back-propagation had its module (run with PYTHONPATH=that tree)
    from lbkan_fmu.networks.kan_kernels import kan_backward_add
from plants.four_state import advance_known, drift, scratch


@njit(cache=True)
def _reference(n, ref, xd, xd_dot):
    for k in range(n):
        sinusoid_into(k * 1e-3, ref, xd, xd_dot)


@njit(cache=True)
def _forward(n, x, theta, ip, fp, work, phi):
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)         # the input moves, so no call can be hoisted
        kan_forward(x, theta, ip, fp, work, phi)


@njit(cache=True)
def _backward_add(n, e, theta, ip, fp, work):
    for k in range(n):
        kan_backward_add(e, 1e-12, theta, ip, fp, work)


@njit(cache=True)
def _sums(n, theta):
    s = 0.0
    for k in range(n):
        s += dot(theta, theta) + rescale_to_ball(theta, 1e9)
    return s


@njit(cache=True)
def _drift(n, x, f):
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        drift(x, f)


@njit(cache=True)
def _rk4(n, x, u, f, pp, work, pt):
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        drift(x, f)
        advance_known(k * 1e-3, 1e-3, x, u, f, pp, work, pt)


@njit(cache=True)
def _lb_step(n, kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, u, phi, ranges):
    s = 0.0
    for k in range(n):
        x[0] = 0.3 + 1e-6 * (k % 7)
        s += lb_step(kind, x, xd, xd_dot, theta, state, ip, fp, work, g, e, gains, 1e-3, u, phi, ranges)
    return s


#: Candidates of the search block's job; its calls are timed at ``--calls`` / BLOCK_CALLS.
BLOCK, BLOCK_CALLS = 48, 100


def _block(loop, thetas, n):
    """``n`` steps of a search block from ``thetas`` (C, p) on ``loop`` (a SearchLoop)."""
    return kan_block_costs(np.ascontiguousarray(thetas.T), loop._replace(n_steps=n))


def jobs():
    """``{name: run(n)}`` on the paper scenario's objects (θ̂ scaled into the ball: the fused step's usual path)."""
    loop = search_problem(sc.Scenario(), "lbkan", 1.0, 10**6)
    thetas = draw_candidates(sc.Scenario(), "lbkan", BLOCK, 10**6)
    s = setup(sc.Scenario(), 0)
    ctrl = s.controller
    ctrl.reset()
    kind, theta, state, ip, fp, work, g, gains, ranges = unpack(ctrl.kernel_arrays())
    theta *= 0.1
    ref, pp = s.reference.params(), s.plant.params
    x = np.array([0.3, -0.2, 0.5, 0.1])
    xd, xd_dot, phi, u, f = (np.zeros(4) for _ in range(5))
    e = np.array([0.1, -0.2, 0.05, 0.3])
    pw, pt = scratch(1)
    kan_forward(x, theta, ip, fp, work, phi)
    th = theta.copy()
    return {
        "reference (sin and cos, 4 components)": lambda n: _reference(n, ref, xd, xd_dot),
        "KAN forward pass": lambda n: _forward(n, x, theta, ip, fp, work, phi),
        "KAN back-propagation + update": lambda n: _backward_add(n, e, th, ip, fp, work),
        "||theta||^2 and the rescale": lambda n: _sums(n, th),
        "plant drift f(x)": lambda n: _drift(n, x.copy(), f),
        "plant RK4 step (with f(x_k))": lambda n: _rk4(n, x.copy(), u, f, pp, pw, pt),
        "lb_step (the controller's whole step)": lambda n: _lb_step(n, kind, x, xd, xd_dot, theta.copy(), state, ip,
                                                                    fp, work, g, e, gains, u, phi, ranges),
        f"search block step ({BLOCK} candidates)": lambda n: _block(loop, thetas, n),
    }


def timed(reps: int, calls: int) -> None:
    runs = jobs()
    for run in runs.values():
        run(10)                                     # compile or load
    ns = {name: [] for name in runs}
    for _ in range(reps):
        for name, run in runs.items():
            n = max(1, calls // BLOCK_CALLS) if name.startswith("search block") else calls
            start = time.perf_counter()
            run(n)
            ns[name].append((time.perf_counter() - start) / n * 1e9)
    print(f"ns per call, median of {reps} interleaved timings of {calls} calls:")
    for name, v in ns.items():
        print(f"  {name:40s} {statistics.median(v):9.1f}")


def counted() -> None:
    callgrind.report(callgrind.count(__file__, jobs()), 40)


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
