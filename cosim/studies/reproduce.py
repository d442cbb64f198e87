"""``lbkan-fmu reproduce``: the paper's Table I end to end — a Monte Carlo search per network, then the comparison.

For each of Lb-KAN, Lb-DNN and Lb-LSTM: :func:`cosim.studies.init_search.search`
picks the best of ``candidates`` random ``θ̂(0)`` on the search scenario
(its own seed, never an evaluation seed); then :func:`cosim.studies.compare.compare`
runs the three networks from those initialisations on the evaluation seeds
``0 … runs−1``.  The result is printed beside the paper's Table I and
written as ``table1.md`` and ``table1.csv``, next to everything ``compare``
writes and the three ``init-<network>.npz`` files.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from cosim.config import scenario as sc
from cosim.loop.stop import sigterm_as_interrupt
from cosim.storage.batch import write_table
from cosim.storage.init_files import save_init
from cosim.storage.folders import Lock, claim_folder
from cosim.storage.names import init_file, make_dir, number, plus_minus
from cosim.studies.screening import DEFAULT_VERIFY
from lbkan_fmu import registry

#: Paper Table I (20 runs, mean ± std): ``(‖e‖, ‖f − Φ̂‖)`` per network (docs/method.md §6).
PAPER = {"lbkan": ((0.288, 0.0169), (1.04, 0.139)),
         "lblstm": ((0.292, 0.0176), (1.31, 0.195)),
         "lbdnn": ((0.293, 0.0167), (1.27, 0.189))}
PAPER_IMPROVEMENT = {"lblstm": 20.2, "lbdnn": 18.0}
#: The networks of Table I, in the registry's order, and their names alone (``KAN``).
NETWORKS = tuple(k for k in registry.networks() if k in PAPER)
LABEL = {k: registry.get(k).short for k in NETWORKS}


@dataclasses.dataclass(frozen=True)
class Settings:
    """What ``reproduce`` runs; ``quick()`` is the under-a-minute version.

    ``runs`` evaluation seeds; the searches' ``candidates``, ``horizon`` and ``workers``, ``exact``
    (every candidate scored by the exact loop, ``init-search --exact``) and ``verify`` (the least
    candidates re-scored exactly after screening, ``--verify``).
    """

    runs: int = 20
    candidates: int = 1000
    horizon: float = 60.0
    workers: int = 2
    exact: bool = False
    verify: int = DEFAULT_VERIFY

    @classmethod
    def quick(cls, workers: int) -> "Settings":
        return cls(runs=3, candidates=50, horizon=10.0, workers=workers)

    def searching(self, exact: bool, verify: int) -> "Settings":
        """These settings with the searches' ``exact`` and ``verify``."""
        return dataclasses.replace(self, exact=exact, verify=verify)


def with_inits(scenario: sc.Scenario, files: dict) -> sc.Scenario:
    """The scenario with ``[controller.<network>] init`` set to each file."""
    c = scenario.controller
    changes = {k: dataclasses.replace(getattr(c, k), init=str(path)) for k, path in files.items()}
    return scenario.replace(controller=dataclasses.replace(c, **changes))


class ReproduceInterrupted(KeyboardInterrupt):
    """``reproduce`` stopped by SIGINT/SIGTERM: what was kept, in the message (the CLI says it, exits 130)."""


def reproduce(scenario: sc.Scenario, settings: Settings, out: Path, progress=None, log=print, batch_progress=None,
              force: bool = False, phase=None):
    """Search, compare, tabulate; return ``(batch result, table rows, search results)``.

    ``progress(kind)``: the progress callback of each search; ``batch_progress``: the comparison's
    (:func:`cosim.studies.sweep.sweep`); ``phase(line)``: one line as each phase starts (the search of
    each network, the runs) and at the end, with the time elapsed.  A folder holding results is refused
    before the searches (:func:`cosim.storage.folders.claim_folder`) unless ``force``; the folder's lock
    is held throughout.  SIGINT/SIGTERM during a search or the runs: :class:`ReproduceInterrupted`
    (the init files of the finished searches and the finished runs stay on disk; no table); between
    them, SIGTERM is a KeyboardInterrupt as SIGINT is (main thread only).
    """
    with Lock(make_dir(out), "reproduce"), sigterm_as_interrupt():
        claim_folder(out, "reproduce", force)
        return _reproduce(scenario, settings, Path(out), progress, log, batch_progress, phase)


def _reproduce(scenario, settings, out, progress, log, batch_progress, phase):
    from cosim.loop import stop
    from cosim.studies.compare import compare
    from cosim.studies.init_search import DEFAULT_SEARCH_SEED, SearchInterrupted, format_summary, search

    files, searches = {}, {}
    start = time.perf_counter()
    say = (lambda text: phase(f"{text} ({time.perf_counter() - start:.1f} s elapsed)")) if phase else (lambda _: None)
    for kind in NETWORKS:
        say(f"{kind}: searching {settings.candidates} candidates θ̂(0), J over {settings.horizon:g} s")
        with stop.handling():           # SIGINT/SIGTERM: no new block of candidates starts
            try:
                res = search(scenario, kind, settings.candidates, settings.horizon, DEFAULT_SEARCH_SEED,
                             settings.workers, progress(kind) if progress else None, eval_seeds=range(settings.runs),
                             exact=settings.exact, verify=settings.verify)
            except SearchInterrupted:
                kept = f"{', '.join(f.name for f in files.values())} kept in {out}/" if files else "nothing kept"
                raise ReproduceInterrupted(f"the {kind} search was stopped by {stop.signal_name()}; {kept}; "
                                           f"no table written") from None
        files[kind] = init_file(out, kind)
        save_init(files[kind], res)
        searches[kind] = res
        log(format_summary(res))
    say(f"runs: {settings.runs} seeds x {len(NETWORKS)} networks")
    batch = compare(with_inits(scenario, files), list(NETWORKS), settings.runs, 0, settings.workers, out,
                    batch_progress)
    if batch.interrupted:
        raise ReproduceInterrupted(f"{len(batch.runs)} of {settings.runs * len(NETWORKS)} runs done, kept in {out}/ "
                                   f"with the init files; no table written")
    rows = table_rows(batch)
    write_table(out, format_table(rows, batch.improvement, settings, time.perf_counter() - start), rows,
                batch.improvement)
    say("done")
    return batch, rows, searches



def table_rows(batch) -> list[dict]:
    rows = []
    for r in batch.table:
        k = r["controller"]
        (pe, pes), (pf, pfs) = PAPER[k]
        rows.append({"network": LABEL[k], "controller": k, "runs": r["completed"],
                     "rms_e": r["rms_e_mean"], "rms_e_std": r["rms_e_std"],
                     "rms_f": r["rms_f_mean"], "rms_f_std": r["rms_f_std"],
                     "rms_e_ss": r["rms_e_ss_mean"], "rms_f_ss": r["rms_f_ss_mean"],
                     "paper_e": pe, "paper_e_std": pes, "paper_f": pf, "paper_f_std": pfs})
    return rows


def format_table(rows, improvement, settings: Settings, wall_s: float) -> str:
    """Our Table I beside the paper's, as Markdown."""
    lines = [f"Table I, reproduced: {settings.runs} runs, best of {settings.candidates} θ̂(0) per network "
             f"(J over {settings.horizon:g} s), {wall_s:.0f} s wall",
             "",
             "| network | ‖e‖ ours | ‖e‖ paper | ‖f − Φ̂‖ ours | ‖f − Φ̂‖ paper | ‖e‖ ours, t ≥ 10 s | ‖f − Φ̂‖ ours, t ≥ 10 s |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['network']} | {plus_minus(r['rms_e'], r['rms_e_std'], '.3f', '.4f')} | "
                     f"{r['paper_e']} ± {r['paper_e_std']} | {plus_minus(r['rms_f'], r['rms_f_std'], '.3f')} | "
                     f"{r['paper_f']} ± {r['paper_f_std']} | {number(r['rms_e_ss'], '.3f')} | "
                     f"{number(r['rms_f_ss'], '.3f')} |")
    lines.append("")
    for k, pct in improvement.items():
        lines.append(f"KAN's ‖f − Φ̂‖ is {abs(pct):.1f} % {'lower' if pct >= 0 else 'higher'} than {LABEL[k]}'s "
                     f"(paper: {PAPER_IMPROVEMENT[k]:.1f} % lower)")
    return "\n".join(lines)
