"""What a run adds beside its Recorder: the companion observers, and the check of the metric sums.

The Recorder keeps the closed loop's series; an input map or actuator limits
add the law's ``v`` and the clipped channels, an FMU's ``[plant] observe``
its further outputs.  Their arrays join ``timeseries.npz``
(:func:`cosim.run.runner.write_results`); observed String and Binary outputs
go to :data:`STRINGS` (:func:`write_strings`).  :func:`metrics_checked` fails a
run whose state stayed finite but whose metric sums overflowed.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

from cosim.loop.inputs import InputsObserver
from cosim.loop.master import FAILED, Outcome
from cosim.loop.outputs import OutputsObserver
from lbkan_fmu.errors import RunError

#: The run folder's file of observed String / Binary outputs: ``t,name,value`` at each change (Binary as hex).
STRINGS = "strings.csv"


def companions(controller, plant, n_steps: int, every: int, nonfinite: str = "fail") -> list:
    """The observers whose series join the Recorder's: ``v`` and the clipped channels
    (:class:`cosim.loop.inputs.InputsObserver`, for a controller behind an input map or
    limits), the plant's observed outputs (:class:`cosim.loop.outputs.OutputsObserver`,
    written as ``observe.<label>``; ``nonfinite``: ``[plant] observe_nonfinite``)."""
    out = []
    if hasattr(controller, "clipped_summary"):
        out.append(InputsObserver(controller, n_steps, every))
    if getattr(plant, "observe_groups", None) or getattr(plant, "observes_text", False):
        out.append(OutputsObserver(plant, n_steps, every, nonfinite))
    return out


def companion_arrays(rec) -> dict:
    """The companions' series for ``timeseries.npz``: ``v``, ``clipped``, ``observe.<label>``."""
    out = {}
    for c in rec.companions:
        prefix = "observe." if isinstance(c, OutputsObserver) else ""
        out.update({prefix + k: v for k, v in c.arrays().items()})
    return out


def write_strings(out: Path, plant) -> None:
    """:data:`STRINGS` in the run folder ``out`` when the plant observes String or Binary outputs."""
    if not getattr(plant, "observes_text", False):
        return
    path = Path(out) / STRINGS
    try:
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(("t", "name", "value"))
            w.writerows((repr(float(t)), name, text) for t, name, text in plant.text_changes)
    except OSError as exc:
        raise RunError(f"{path}: cannot write ({exc.strerror or exc})") from None


def metrics_checked(outcome: Outcome, rec) -> Outcome:
    """``outcome`` failed when a metric sum overflowed (a finite state can still square past 1.8e308)."""
    if outcome.status == FAILED:
        return outcome
    bad = [name for name, v in rec.metrics().items() if name in ("rms_e", "rms_f") and v == math.inf]
    if not bad:
        return outcome
    return dataclasses.replace(outcome, status=FAILED, message=f"the metric sum of {bad[0]} is not finite "
                                                               f"(overflow) by t={outcome.t_end:g}")
