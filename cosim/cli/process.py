"""The console script's process: the collector while it starts, its exit.

:func:`collector_paused` keeps the cyclic garbage collector off while a command imports its
modules; :func:`stdout_closed` and :func:`exit_now` end the process as a Unix tool ends
(:func:`cosim.cli.main`).
"""

from __future__ import annotations

import contextlib
import gc
import sys

#: The exit status after standard output closed early (``| head``): 128 + SIGPIPE.
EXIT_STDOUT_CLOSED = 141


@contextlib.contextmanager
def collector_paused():
    """The cyclic garbage collector off while the block imports modules, then what is alive frozen.

    A run's imports (numba's types and templates, the project's kernels; about 100 000 objects, 400
    of them garbage) would otherwise run some 180 collections, 30-40 ms of the 0.4-s paper ``run``
    (``benchmarks/bench_startup.py``, its collector line), and free nothing.  :func:`gc.freeze` then
    moves them to the permanent generation, which no later collection scans: module objects live as
    long as the process anyway.  The collector is as before once the block ends (on, unless the caller
    had it off), for the run's own work and any compile (numba's make cyclic garbage: a cold compile
    without the collector took twice the memory).
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was:
            gc.enable()


def stdout_closed() -> int:
    """Exit status 141 (128 + SIGPIPE, as ``yes | head -1``) once the reader of stdout has gone.

    The Python documentation's recipe: point stdout at the null device so the
    flush at exit cannot raise again; nothing more is said (the reader left).
    """
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real stdout (in-process caller): nothing to redirect
        pass
    return EXIT_STDOUT_CLOSED


def exit_now(code: int) -> None:
    """End the console script's process with ``code`` without the interpreter's teardown.

    Freeing every module at exit (numba's and LLVM's above all) takes
    0.1-0.7 s, up to a fifth of a warm ``run``; the results are written and
    closed by then, so skipping it loses nothing.  The ``atexit`` handlers
    still run (multiprocessing's, temporary folders' finalizers, logging's),
    except after an interrupt (130), where the process must end within the
    promised second of the signal.  While other threads run (none of ours
    do), the ordinary exit, which waits for them, is kept.
    """
    import atexit
    import logging
    import os
    import threading

    if code != 130:
        if threading.active_count() > 1:
            return
        atexit._run_exitfuncs()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):       # a closed pipe (| head): nothing more can be said
            pass
    os._exit(code)
