"""Stopping a run on SIGINT or SIGTERM: a flag the loops read between chunks of steps.

A compiled loop cannot see a signal (no Python runs inside it), and a Python
``KeyboardInterrupt`` raised at an arbitrary bytecode would leave a run's
results half written.  So while :func:`handling` is active, SIGINT and
SIGTERM only set a flag (and pass the signal on to the child processes
registered with :func:`watch`); the fused loop checks it between chunks of
:data:`CHUNK_STEPS` steps, the generic master every :data:`CHECK_EVERY` steps,
the search between blocks.  A loop that sees it ends with status
:data:`INTERRUPTED`; what was done is written and the CLI exits with
:data:`EXIT_INTERRUPTED`.  A second signal more than :data:`INSIST_AFTER_S` after
the first raises ``KeyboardInterrupt`` (the user insists).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

#: The status of a run stopped by a signal (beside truncated / terminated / failed).
INTERRUPTED = "interrupted"
#: 128 + SIGINT, what a shell reports for a command stopped by Ctrl-C.
EXIT_INTERRUPTED = 130
#: Steps of the fused loop between two looks at the flag (and two flushes of the
#: recorded rows): ~30 ms of compiled steps (~0.15 s on a loaded machine), well
#: below the 1-s promise, and too few calls to cost anything measurable.
CHUNK_STEPS = 1 << 15
#: Steps of the generic (Python) master between two looks at the flag.
CHECK_EVERY = 256

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: A second signal this long after the first raises KeyboardInterrupt (sooner: the same
#: stop arriving twice, e.g. Ctrl-C to the process group and the parent's forward).
INSIST_AFTER_S = 1.0
_state = {"signal": 0, "at": 0.0}
_children: set[int] = set()


def requested() -> bool:
    """A stop was asked for (a signal arrived while :func:`handling` was active)."""
    return _state["signal"] != 0


def signal_name() -> str:
    """``"SIGINT"`` / ``"SIGTERM"`` of the stop asked for (``""`` if none)."""
    return signal.Signals(_state["signal"]).name if _state["signal"] else ""


def _handler(signum, frame):
    if _state["signal"]:
        if time.monotonic() - _state["at"] > INSIST_AFTER_S:
            raise KeyboardInterrupt
        return
    _state["signal"], _state["at"] = signum, time.monotonic()
    for pid in list(_children):
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)


@contextlib.contextmanager
def handling():
    """SIGINT and SIGTERM set the stop flag inside the block (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in _SIGNALS}
    _state["signal"] = 0
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _state["signal"] = 0            # a later run in this process (a library user's) starts afresh


@contextlib.contextmanager
def sigterm_as_interrupt(message: str = ""):
    """SIGTERM raises ``KeyboardInterrupt(message)`` inside the block, as SIGINT does, for commands
    with no chunked loop to stop (``fmu export``'s compile, ``reproduce`` between its phases); main
    thread only, elsewhere a no-op (signals reach the main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def raise_interrupt(signum, frame):
        raise KeyboardInterrupt(message)

    old = signal.signal(signal.SIGTERM, raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def in_child() -> None:
    """In a forked child: the parent's children are not this one's (a stop asked before the
    fork stays asked)."""
    _children.clear()


def watch(pid: int) -> None:
    """Pass a stop on to the child process ``pid`` (as SIGTERM) until :func:`unwatch`."""
    _children.add(pid)
    if requested():
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)


def unwatch(pid: int) -> None:
    _children.discard(pid)
