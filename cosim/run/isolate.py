"""Run whole simulations in child processes, so that a plant that crashes its process
(an FMU calling ``abort()``, a segfault in a binary) takes down only its own run.

The unit of isolation is a whole run, not a step: the child builds the plant,
runs the master loop and writes its results; the parent only waits.  The one
thing shared per step is the time reached, a raw shared double the child's
:class:`ProgressObserver` stores into (no lock, no message), so a crash can be
reported with the time it happened at.

:func:`run_many` keeps up to ``workers`` children alive at once; the results
come back in task order whatever the worker count, and every task is
deterministic, so the numbers never depend on it.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import shutil
import signal
import tempfile
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait

from cosim.loop import stop
from cosim.storage.names import RUN_TMP_PREFIX


@dataclass(frozen=True)
class ChildResult:
    """What came back from one child.

    ``status``: ``"ok"`` (``value`` holds the function's return), ``"error"``
    (a project error: ``error_type`` is ``"config"`` or ``"run"``),
    ``"exception"`` (a bug: ``message`` holds the traceback) or ``"crashed"``
    (the process died: ``signal_name``); ``t_reached`` is the last time the
    child reported.
    """

    status: str
    value: object = None
    message: str = ""
    error_type: str = ""
    signal_name: str = ""
    t_reached: float = float("nan")

    @property
    def where(self) -> str:
        """``"at t = 1.25 s"``; ``"before its first step"`` when the child reported no time, ``"in its first
        chunk of steps"`` when it had started stepping (``t_reached`` −inf: a loop that reports its time
        per chunk written, :func:`cosim.storage.chunks.report_progress_to`)."""
        if math.isfinite(self.t_reached):
            return f"at t = {self.t_reached:g} s"
        return "in its first chunk of steps" if self.t_reached == -math.inf else "before its first step"


class ProgressObserver:
    """Stores ``t_k`` into a shared double every step (for crash reports)."""

    def __init__(self, shared):
        self.shared = shared

    @property
    def compiled_time(self):
        """The shared double as an ndarray (1,), which the compiled FMU loop writes ``t_k`` into itself
        (:mod:`cosim.loop.fmu_fast`); None for a ``shared`` it cannot see into."""
        import ctypes

        import numpy as np

        s = self.shared
        if isinstance(s, ctypes.c_double):      # a RawValue("d") of run_many
            return np.ctypeslib.as_array(ctypes.pointer(s), shape=(1,))
        view = getattr(s, "array_view", None)   # a worker's slot (cosim.run.pool)
        return view() if view is not None else None

    def observe(self, k, t, x, xd, u, controller):
        self.shared.value = t

    def finish(self, steps, status):
        pass


def start_context():
    """The multiprocessing context of the child runs (:func:`run_many`, :func:`run_one`, the process pool).

    Fork: children inherit the already-loaded compiled kernels (no JIT start-up
    per run); spawn where fork is unavailable.
    """
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def _child(conn, fn, args, shared, tmp):
    import faulthandler
    import os
    import tempfile

    from lbkan_fmu.errors import ConfigError, LbkanError

    # The child's temporary files (an FMU's extraction folder) go into a folder
    # the parent removes, so that even a crashed run leaves nothing behind.
    os.environ["TMPDIR"] = tmp
    tempfile.tempdir = tmp
    # A crash is reported by the parent (signal, time reached); a fault handler
    # inherited from the parent (pytest enables one) would only add a Python
    # stack dump of the dying child to the output.
    faulthandler.disable()
    stop.in_child()
    try:
        value = fn(*args, progress=shared)
        conn.send(("ok", value, "", ""))
    except LbkanError as exc:
        conn.send(("error", None, str(exc), "config" if isinstance(exc, ConfigError) else "run"))
    except BaseException:                 # a bug, not the user's input: keep the traceback
        conn.send(("exception", None, traceback.format_exc(), ""))
    finally:
        conn.close()


class _Running:
    def __init__(self, ctx, fn, args):
        self.shared = ctx.RawValue("d", float("nan"))
        # Absolute whatever tempfile.tempdir says: the child unpacks FMUs here (resources as a file URI).
        self.tmp = os.path.abspath(tempfile.mkdtemp(prefix=RUN_TMP_PREFIX))
        self.recv, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child, args=(send, fn, args, self.shared, self.tmp), daemon=True)
        self.proc.start()
        stop.watch(self.proc.pid)        # a SIGINT/SIGTERM of a `run` reaches the child's loop
        send.close()

    def collect(self) -> ChildResult:
        """Called when the pipe is readable: a message, or end-of-file because the child died."""
        try:
            message = self.recv.recv()
        except (EOFError, OSError):
            message = None
        self.proc.join()
        stop.unwatch(self.proc.pid)
        self.recv.close()
        shutil.rmtree(self.tmp, ignore_errors=True)
        t = self.shared.value
        if message is not None:
            status, value, text, kind = message
            return ChildResult(status, value, text, kind, t_reached=t)
        code = self.proc.exitcode
        if code is not None and code < 0:
            name = signal.Signals(-code).name
        else:
            name = f"exit code {code}"
        return ChildResult("crashed", signal_name=name, t_reached=t)


def run_many(fn, arg_list, workers: int):
    """``[fn(*args, progress=shared) for args in arg_list]``, each in its own child process.

    Parameters
    ----------
    fn : callable
        Must accept the keyword ``progress`` (a shared double, or pass it to a
        :class:`ProgressObserver`) and return something picklable.
    arg_list : sequence of tuple
    workers : int
        At most this many children at once.

    Returns
    -------
    list of ChildResult, in the order of ``arg_list``.
    """
    ctx = start_context()
    pending = list(enumerate(arg_list))[::-1]
    running: dict[object, tuple[int, _Running]] = {}
    results: list[ChildResult | None] = [None] * len(arg_list)
    try:
        while pending or running:
            while pending and len(running) < workers:
                i, args = pending.pop()
                child = _Running(ctx, fn, args)
                running[child.recv] = (i, child)
            # Wait on the pipes, not the processes: a child blocked sending a large
            # result would otherwise never exit.
            for conn in wait(list(running)):
                i, child = running.pop(conn)
                results[i] = child.collect()
    finally:
        for _, child in running.values():       # interrupted: leave no orphans
            child.proc.terminate()
            child.proc.join()
            shutil.rmtree(child.tmp, ignore_errors=True)
    return results


def run_one(fn, args) -> ChildResult:
    """:func:`run_many` for a single task."""
    return run_many(fn, [args], 1)[0]
