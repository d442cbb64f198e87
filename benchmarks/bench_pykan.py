"""The Lb-KAN controller step against pykan's KAN doing the same work, timed in one run.

One step of the adaptive controller is a forward pass, a back-propagation of
the tracking error ``e`` (``Φ̂'ᵀe``) and the update ``θ̂ += hγ Φ̂'ᵀe``.  The
script times, on the paper's network (widths (4, 6, 4, 4), G = 5, cubic
splines):

* ours: :func:`lbkan_fmu.lyapunov.lb_step` in a compiled loop with the
  reference and no plant (``controller_alone`` of ``bench_fmu_loop.py``),
  and the fused closed loop with the built-in plant (``lbkan-fmu run``'s path);
* pykan (``kan.KAN``, if pykan and torch are installed; skipped otherwise):
  ``φ = model(x)``, ``(φ·e).sum().backward()`` (the parameters' gradient is
  ``Φ̂'ᵀe``), ``p += hγ p.grad`` under ``no_grad``, one sample at a time as
  the controller runs, eagerly and, where it compiles, with
  ``torch.compile``; one torch thread, as ours runs on one core.

pykan's KAN carries more parameters per edge than ours (a per-edge SiLU and
spline scale, the symbolic branch); the figure compares the work a
controller step needs done by each library, not identical arithmetic.
Prints medians of ``--reps`` repetitions and the ratios.

Usage: ``python benchmarks/bench_pykan.py [--reps 5] [--steps 20000] [--torch-steps 300] [--no-compile]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from bench_fmu_loop import controller_alone
from bench_step import per_step_us
from cosim.config import scenario as sc
from cosim.run.build import setup

H, GAMMA = 1e-3, 4.2


def ours_us(steps: int, reps: int) -> float:
    """µs per :func:`lb_step` (with the reference) in a compiled loop, median of ``reps``."""
    s = setup(sc.Scenario(), 0)
    ref = s.reference.params()
    times = []
    for r in range(reps + 1):                    # the first: loading the machine code
        x = s.plant.reset(s.x0).copy()
        s.controller.reset()
        t = time.perf_counter()
        controller_alone(s.controller.kernel_arrays(), x, 0.0, H, steps, ref)
        if r:
            times.append((time.perf_counter() - t) / steps * 1e6)
    return statistics.median(times)


def pykan_us(steps: int, reps: int, compiled: bool) -> float | None:
    """µs per pykan forward + backward + update, median of ``reps``; None if it cannot run."""
    import torch
    from kan import KAN

    torch.set_num_threads(1)
    # save_act off: pykan would otherwise keep every activation and its statistics for plotting.
    model = KAN(width=[4, 6, 4, 4], grid=5, k=3, seed=0, auto_save=False, symbolic_enabled=False,
                save_act=False).double()
    rng = np.random.default_rng(0)
    xs = torch.tensor(rng.uniform(-2, 2, size=(steps, 1, 4)))
    es = torch.tensor(rng.uniform(-0.1, 0.1, size=(steps, 1, 4)))
    # The parameters the output depends on (the ones a backward pass reaches).
    (model(xs[0]) * es[0]).sum().backward()
    params = [p for p in model.parameters() if p.grad is not None]
    model.zero_grad(set_to_none=True)

    def step(x, e):
        phi = model(x)
        (phi * e).sum().backward()
        with torch.no_grad():
            for p in params:
                p += H * GAMMA * p.grad
                p.grad = None

    print(f"pykan parameters updated     : {sum(p.numel() for p in params)} (ours: 576)")
    if compiled:
        try:
            step = torch.compile(step)
            step(xs[0], es[0])
        except Exception as exc:                     # noqa: BLE001 — any failure means "not measured"
            print(f"torch.compile               : not measured ({type(exc).__name__}: {str(exc)[:80]})")
            return None
    times = []
    for r in range(reps + 1):
        t = time.perf_counter()
        for k in range(steps):
            step(xs[k], es[k])
        if r:
            times.append((time.perf_counter() - t) / steps * 1e6)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20_000, help="steps per repetition of ours")
    ap.add_argument("--torch-steps", type=int, default=300, help="steps per repetition of pykan")
    ap.add_argument("--no-compile", action="store_true", help="skip torch.compile")
    args = ap.parse_args()
    ours = ours_us(args.steps, args.reps)
    print(f"ours, lb_step + reference    : {ours:.3f} us/step (median of {args.reps})")
    print(f"ours, fused closed loop      : {per_step_us(args.steps, True, args.reps):.3f} us/step (with the plant)")
    try:
        import kan  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        print(f"pykan                        : skipped (cannot import {exc.name}; pip install pykan torch and pykan's own"
              " requirements to compare)")
        return
    eager = pykan_us(args.torch_steps, args.reps, False)
    print(f"pykan eager                  : {eager:.1f} us/step  ({eager / ours:.0f} x ours)")
    if not args.no_compile:
        comp = pykan_us(args.torch_steps, args.reps, True)
        if comp is not None:
            print(f"pykan torch.compile          : {comp:.1f} us/step  ({comp / ours:.0f} x ours)")


if __name__ == "__main__":
    main()
