"""``init-search`` on the paper-plant FMU next to the built-in plant's search, in one run.

Prints the wall time of :func:`cosim.studies.init_search.search` (Lb-KAN,
``--candidates`` × ``--horizon`` s, ``--workers`` workers) on the project's
``four_state_fmi2`` co-simulation FMU (worker processes, each running
blocks of candidates on one FMU instance each, :mod:`cosim.studies.fmu_search`) and on
the built-in plant (the batched compiled lanes), their ratio (target ≤ 4)
and whether both picked the same candidate with the same costs (the FMU
integrates the same RK4).  Each search is run once after a warm-up search of
two short candidates that loads the compiled code.

Usage: ``PYTHONPATH=. python benchmarks/bench_fmu_search.py [--candidates 100] [--horizon 60] [--workers 2]``
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.config import scenario as sc
from cosim.studies.init_search import search
from fmus.build_fmus import build_fmu

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.scenario_text import paper_fmu  # noqa: E402
from options import options  # noqa: E402  (this folder: the scripts run as `python benchmarks/...`)


def main() -> None:
    args = options(__doc__, candidates=100, horizon=60.0, workers=2)
    with tempfile.TemporaryDirectory(prefix="bench-fmu-search-") as tmp:
        fmu = build_fmu("four_state_fmi2", Path(tmp) / "fmus")
        path = Path(tmp) / "fmu.toml"
        path.write_text(paper_fmu(fmu, args.horizon) + "[plant.start_values]\n")
        scenarios = {"FMU (four_state_fmi2 CS)": sc.load(path), "built-in plant": sc.Scenario()}
        results, wall = {}, {}
        for name, scen in scenarios.items():
            search(scen, "lbkan", 2, 0.01, workers=args.workers)        # warm-up: load the compiled code
            start = time.perf_counter()
            results[name] = search(scen, "lbkan", args.candidates, args.horizon, workers=args.workers)
            wall[name] = time.perf_counter() - start
    print(f"init-search lbkan, {args.candidates} candidates x {args.horizon:g} s, {args.workers} workers:")
    steps = args.candidates * round(args.horizon / 1e-3)
    for name, t in wall.items():
        print(f"  {name:26s}: {t:8.1f} s  ({t / steps * 1e6 * args.workers:.2f} µs per candidate-step per worker)")
    fmu_r, builtin = results.values()
    a, b = wall.values()
    print(f"  ratio FMU / built-in      : {a / b:8.2f}  (target <= 4)")
    rel = np.max(np.abs(fmu_r.costs / builtin.costs - 1))
    print(f"  same best candidate       : {fmu_r.index == builtin.index} (index {fmu_r.index}); "
          f"max relative difference of J: {rel:.2e}")


if __name__ == "__main__":
    main()
