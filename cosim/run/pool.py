"""A pool of long-lived worker processes that run many short tasks each, in chunks.

:func:`cosim.run.isolate.run_many` forks one child per run: right for a few
long runs, too slow for thousands of 10-ms ones (a fork, a pipe and a
result per run).  Here ``workers`` processes are forked once (inheriting the
loaded kernels) and take chunks of tasks; each result comes back as soon as
its run ends, so progress and the sweep's journal move per run, not per chunk.

Isolation stays per run: each worker publishes the task it is on and when it
started in a shared array, so when a worker dies (a crash in an FMU) only the
task it was on is marked ``crashed`` — the rest of its chunk goes back to the
queue and a fresh worker takes over — and a task over ``timeout`` seconds gets
its worker killed and is marked ``timeout``.  Workers die with the parent
(``PR_SET_PDEATHSIG`` on Linux; end-of-file on their pipe elsewhere), and the
parent kills them when it is interrupted, so no process is left behind.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import tempfile
import time
import traceback
from multiprocessing.connection import wait

from cosim.storage.chunks import report_progress_to
from cosim.storage.names import RUN_TMP_PREFIX
from cosim.run.isolate import ChildResult, start_context

#: The largest chunk a worker takes at once (short runs); long runs go one by one as the queue empties.
MAX_CHUNK = 64


class _Slot:
    """The ``progress`` a task sees: ``.value = t`` stores the time reached into the shared array."""

    def __init__(self, state):
        self.state = state

    @property
    def value(self):
        return self.state[2]

    @value.setter
    def value(self, t):
        self.state[2] = t

    def array_view(self):
        """The time slot as an ndarray (1,) (written by the compiled FMU loop: ``ProgressObserver.compiled_time``)."""
        import numpy as np

        return np.frombuffer(self.state, dtype=np.float64)[2:3]


def _die_with_parent() -> None:
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)    # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(conn, fn, shared, state, tmp):
    import faulthandler

    from lbkan_fmu.errors import ConfigError, LbkanError

    _die_with_parent()
    # The parent handles Ctrl-C and SIGTERM and then kills the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ["TMPDIR"] = tmp
    tempfile.tempdir = tmp
    faulthandler.disable()
    slot = _Slot(state)
    report_progress_to(slot)        # a built-in plant's run reports its time per chunk written
    while True:
        try:
            chunk = conn.recv()
        except (EOFError, OSError):
            return
        if chunk is None:
            return
        for i, args in chunk:
            state[1] = time.monotonic()
            state[2] = math.nan
            state[0] = i
            try:
                msg = (i, "ok", fn(shared, *args, progress=slot), "", "")
            except LbkanError as exc:
                msg = (i, "error", None, str(exc), "config" if isinstance(exc, ConfigError) else "run")
            except Exception:
                msg = (i, "exception", None, traceback.format_exc(), "")
            conn.send(msg)
        state[0] = -1


class _Worker:
    def __init__(self, ctx, fn, shared, tmp_root):
        self.state = ctx.RawArray("d", [-1.0, 0.0, math.nan])
        # Absolute: the worker's TMPDIR is where an FMU is unpacked, and an FMU is handed its
        # resources as a file URI, which a relative path cannot be (a relative --out).
        self.tmp = os.path.abspath(tempfile.mkdtemp(prefix=RUN_TMP_PREFIX, dir=tmp_root))
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker, args=(child, fn, shared, self.state, self.tmp), daemon=True)
        self.proc.start()
        child.close()
        self.chunk: dict[int, tuple] = {}         # index -> args, sent and not yet answered

    def send(self, chunk) -> None:
        self.chunk.update(chunk)
        self.conn.send(list(chunk.items()))

    def current(self) -> int | None:
        i = int(self.state[0])
        return i if i in self.chunk else None

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()
        shutil.rmtree(self.tmp, ignore_errors=True)


def _crash_result(worker: _Worker) -> ChildResult:
    code = worker.proc.exitcode
    name = signal.Signals(-code).name if code is not None and code < 0 else f"exit code {code}"
    return ChildResult("crashed", signal_name=name, t_reached=worker.state[2])


def timed_out(timeout: float, t_reached: float) -> ChildResult:
    """The result of a task stopped after ``timeout`` s: the time it reached, or that it took no step
    (:attr:`cosim.run.isolate.ChildResult.where`)."""
    where = f"t = {t_reached:g} s reached" if math.isfinite(t_reached) else \
        "in the first chunk of steps" if t_reached == -math.inf else "before the first step"
    return ChildResult("timeout", message=f"timed out after {timeout:g} s ({where})", t_reached=t_reached)


def run_chunked(fn, shared, arg_list, workers: int, timeout: float | None = None, tmp_root=None):
    """Yield ``(i, ChildResult)`` for ``fn(shared, *arg_list[i], progress=slot)`` as each task ends.

    Parameters
    ----------
    fn : callable
        Picklable only for the spawn start method; ``shared`` is handed to
        every worker once (the base scenario), not with every task.
    arg_list : sequence of tuple
    workers : int
    timeout : float, optional
        Seconds a task may take; over it, its worker is killed and the task
        gets ``ChildResult("timeout")``.
    tmp_root : path, optional
        Where the workers' temporary folders go (removed when they end).

    Notes
    -----
    Closing the generator (or an exception in the caller, Ctrl-C) kills
    every worker and removes their temporary folders.
    """
    ctx = start_context()
    pending = list(enumerate(arg_list))[::-1]
    pool: list[_Worker] = []
    try:
        while pending or any(w.chunk for w in pool):
            idle = [w for w in pool if not w.chunk]
            while pending and len(pool) < workers:
                pool.append(_Worker(ctx, fn, shared, tmp_root))
                idle.append(pool[-1])
            for w in idle:
                if not pending:
                    break
                size = max(1, min(MAX_CHUNK, len(pending) // (4 * workers)))
                w.send(dict(pending.pop() for _ in range(min(size, len(pending)))))
            busy = [w for w in pool if w.chunk]
            ready = wait([w.conn for w in busy], timeout=0.2 if timeout else None)
            for w in busy:
                if w.conn in ready:
                    try:
                        while w.conn.poll():
                            i, status, value, text, kind = w.conn.recv()
                            del w.chunk[i]
                            yield i, ChildResult(status, value, text, kind, t_reached=w.state[2])
                        continue
                    except (EOFError, OSError):
                        pass
                    w.proc.join()
                    result, i = _crash_result(w), w.current()
                elif timeout and w.current() is not None and time.monotonic() - w.state[1] > timeout:
                    i = w.current()
                    w.proc.kill()
                    w.proc.join()
                    result = timed_out(timeout, w.state[2])
                else:
                    continue
                if i is None:                    # died between two tasks: blame the next one
                    i = min(w.chunk)
                del w.chunk[i]
                pending.extend(sorted(w.chunk.items(), reverse=True))
                w.chunk.clear()
                w.kill()
                pool.remove(w)
                yield i, result
        for w in pool:
            w.conn.send(None)
    finally:
        for w in pool:
            w.kill()


def costs_in_process(fn, shared, tasks, costs, progress, close) -> None:
    """The one-worker form of :func:`costs_in_workers`: ``fn(shared, lo, hi)`` here, task by task.

    Stops before the next task when :func:`cosim.loop.stop.requested`;
    ``close()`` (what the tasks built in this process) at the end, also on
    an exception.
    """
    from cosim.loop import stop

    try:
        for lo, hi in tasks:
            if stop.requested():
                break
            costs[lo:hi] = fn(shared, lo, hi)
            if progress is not None:
                progress(hi, costs.shape[0])
    finally:
        close()


def costs_in_workers(fn, shared, tasks, costs, workers: int, progress, failed) -> list:
    """Run ``fn(shared, lo, hi)`` for each ``(lo, hi)`` of ``tasks`` in worker processes into ``costs[lo:hi]``.

    The one result loop of the searches that score candidates in workers
    (:mod:`cosim.studies.fmu_search`, :mod:`cosim.studies.actuated_search`);
    they differ only in what a task that did not end ``"ok"`` means, which
    ``failed(result, lo, hi)`` decides: it raises (the run fails), or returns
    True (a crashed task: its rows ``inf``, and returned for a rescoring one
    at a time when it held more than one row).  ``progress(done, total)``
    as tasks end; stops early when :func:`cosim.loop.stop.requested`.

    Returns
    -------
    list of (int, int)
        The crashed tasks of more than one row.
    """
    from cosim.loop import stop

    total, done, crashed = costs.shape[0], 0, []
    results = run_chunked(fn, shared, tasks, min(workers, len(tasks)))
    try:
        for i, res in results:
            lo, hi = tasks[i]
            if res.status == "ok":
                costs[lo:hi] = res.value
            elif failed(res, lo, hi):
                costs[lo:hi] = math.inf
                if hi - lo > 1:
                    crashed.append((lo, hi))
            done += hi - lo
            if progress is not None:
                progress(done, total)
            if stop.requested():
                break
    finally:
        results.close()
    return crashed
