"""Screen with vectorised math, decide with the exact loop: the built-in plant's search (issue 31).

:func:`screened_costs` scores every candidate with the screening block loop
(:func:`cosim.loop.screen_lanes.screen_costs_of_block`: the exact block loop
with the plant's drift in :mod:`lbkan_fmu.screen_math`'s polynomials), whose
``J`` is within a relative ``δ`` of the exact one (:data:`DELTAS`, by network), then re-scores
with the exact block loop (:data:`cosim.loop.search_lanes.BLOCK_COSTS`) every
candidate of :func:`verify_set`: those whose screening ``J`` is at most
``(1 + 2δ)`` times the best screening ``J``, and at least the ``verify`` best.
The winner is the best *exact* ``J`` among them.

Why that decides as the exact search does: if every candidate's screening
``J`` is within ``δ`` of its exact ``J`` (relatively), the exact winner ``w``
has ``J_s(w) ≤ (1 + δ) J(w) ≤ (1 + δ) J(b) ≤ (1 + δ)/(1 − δ) J_s(b)`` for the
screening best ``b``, and ``(1 + δ)/(1 − δ) ≤ 1 + 2δ + O(δ²)``, so ``w`` is
re-scored; its exact ``J`` is the exact search's (each lane of a block is
bitwise independent of its block-mates), and so is the choice (ties: the
lowest index).  ``δ`` is observed, not derived (the closed loop amplifies the
ulp differences of the drift over the horizon):
``benchmarks/bench_init_search.py --screen 1 --seeds 1000000,1000001,1000002`` prints the largest relative
difference over 3 × 1000 candidates; each of :data:`DELTAS` is its network's with a margin.
"""

from __future__ import annotations

import numpy as np

#: The stated relative tolerance of screening ``J`` against exact ``J``, by network kind: the observed
#: maximum over 3 × 1000 candidates of 60 s (search seeds 10⁶ … 10⁶ + 2) times 3 or more.  Observed
#: (docs/design/search-screening.md): Lb-KAN 3.96e-3 since its projection and rescale are screened
#: too (2026-12-24: 2e-2, a margin of 5), Lb-LSTM 3.30e-3, Lb-DNN 2.79e-3 (1e-2, margins of 3.0, 3.6).
DELTAS = {"lbkan": 2e-2, "lbdnn": 1e-2, "lblstm": 1e-2}
#: Candidates re-scored exactly at least (``init-search --verify``).
DEFAULT_VERIFY = 16


def verify_set(screen: np.ndarray, verify: int, delta: float) -> np.ndarray:
    """Indices (ascending) of the candidates to re-score: screening ``J ≤ (1 + 2δ)·min J`` and the
    ``verify`` least screening ``J`` (diverged ones, ``inf``, only to make up ``verify``)."""
    order = np.argsort(screen, kind="stable")
    chosen = set(order[:max(0, int(verify))].tolist())
    finite = screen[np.isfinite(screen)]
    if finite.size:
        chosen.update(np.flatnonzero(screen <= (1.0 + 2.0 * delta) * finite.min()).tolist())
    return np.array(sorted(chosen), dtype=np.int64)


def screened_costs(evaluate, problem, thetas: np.ndarray, workers: int, progress, block, verify: int,
                   delta: float):
    """``(screen (C,), index (K,), exact (K,))``: every candidate's screening ``J``, the re-scored
    candidates (:func:`verify_set`) and their exact ``J``.

    ``evaluate`` is :func:`cosim.studies.init_search.evaluate` (``costs=`` picks the block loop);
    ``progress`` sees the screening pass.  A signal during screening returns ``index`` empty.
    """
    from cosim.loop import stop
    from cosim.loop.screen_lanes import screen_costs_of_block

    screen = evaluate(problem, thetas, workers, progress, block, costs=screen_costs_of_block)
    if stop.requested():
        return screen, np.zeros(0, dtype=np.int64), np.zeros(0)
    index = verify_set(screen, verify, delta)
    return screen, index, evaluate(problem, thetas[index], workers, None, None)
