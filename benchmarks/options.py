"""The command line of a benchmark script: one ``--name`` option per keyword, typed by its default.

The scripts run as ``python benchmarks/bench_*.py``, so this folder is on
``sys.path`` and they import it as ``from options import options``.
"""

from __future__ import annotations

import argparse


def options(doc: str, **defaults) -> argparse.Namespace:
    """Parse ``sys.argv`` for the options ``defaults`` names (``steps=20_000`` gives ``--steps N``).

    ``doc``'s first line is the ``--help`` description; an option's type is
    its default's (``int``, ``float``, ``str``).
    """
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    for name, default in defaults.items():
        ap.add_argument("--" + name.replace("_", "-"), type=type(default), default=default)
    return ap.parse_args()
