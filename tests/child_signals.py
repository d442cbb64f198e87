"""The CLI children of the interrupt tests start with SIGINT at its default disposition.

A shell that starts the suite in the background (``pytest … &`` without job control) hands every
child SIGINT ignored, and Python then installs no ``KeyboardInterrupt`` handler: a test's SIGINT
would do nothing, and the test would measure how the suite was launched, not the CLI.
"""

from __future__ import annotations

import signal


def sigint_default() -> None:
    """``preexec_fn`` of a child: SIGINT back to ``SIG_DFL`` before ``exec`` (Python then handles it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
