"""Scenario files of the paper plant as an FMU, for the tests that run it through the CLI or ``sc.load``.

Standard library only: test_failures.py also runs against older trees.
"""

from __future__ import annotations


def paper_fmu(fmu, duration, *, interface: str | None = "cs", record_every: int | None = None,
              drift: bool = True) -> str:
    """``[run]`` and ``[plant]`` of a scenario driving the FMU ``fmu`` with the paper plant's variable names.

    The caller appends the rest of ``[plant]`` and any further tables.
    """
    run = f"[run]\nduration = {duration}\n" + ("" if record_every is None else f"record_every = {record_every}\n")
    plant = f'[plant]\nkind = "fmu"\nfmu = "{fmu}"\n' + ("" if interface is None else f'interface = "{interface}"\n')
    plant += 'inputs = ["u1", "u2", "u3", "u4"]\nstates = ["x1", "x2", "x3", "x4"]\n'
    if drift:
        plant += 'drift = ["f1", "f2", "f3", "f4"]\n'
    return run + plant
