"""One component of an SSP system in a process of its own, for FMUs that allow one instance per process.

An FMU whose model description sets ``canBeInstantiatedOnlyOncePerProcess``
may keep process-wide state (a library loaded by name, a solver's or a
licence's globals, fixed file names) that a second instance in the same
process would share, even from its own extraction.  When two components of a
system share such an FMU (the same file, or the same content), the loader
(:func:`plants.ssp.wiring.wire`) marks the second and later ones; the system
builds each of those as an :class:`InstanceProcess`.

Which instances move: the second and later only.  The first stays in the
run's process as an ordinary :class:`~plants.fmu.plant.FMUPlant`: one
instance per process is what the flag allows, so it is as safe there as
anywhere, it costs no round trip per step, and a system whose other
instances were in-process before keeps that component exactly as it was.

The child owns an ordinary :class:`~plants.fmu.plant.FMUPlant` (no second FMU
wrapper: archive, checks, binding, status policy are that class's); the
parent holds this proxy, which meets the interface the SSP master calls
(``reset``, ``step``, ``observed``, ``event_times``, ``x0_default``,
``component_unfit``, ``close``).  One request and one reply per call the
master makes: a step sends ``(t, h, u)`` and gets the states and the extra
outputs read at ``t + h`` back together (what the master reads right after
the step).  Values travel as pickled float64 arrays, bit for bit.

The child is started with :mod:`subprocess` (``python -c``) and talks over a
socket pair passed as a file descriptor: a run's child process is a daemonic
:mod:`multiprocessing` process, which may not start multiprocessing children,
and the FMU's own prints on descriptors 1 and 2 must not mix with the
messages.  The child inherits the run's environment (its temporary folder:
the FMU is extracted where the parent's would be) and ignores SIGINT (the
run's process handles an interrupt and closes the proxy).

Failures come back as the in-process component gives them, the component
named: :class:`~lbkan_fmu.errors.PlantTerminated` (Discard, terminate
requests), :class:`~lbkan_fmu.errors.RunError` (Error, Fatal),
:class:`~lbkan_fmu.errors.ConfigError` (bad set-up).  A child that dies (a
crash in the FMU's binary, a kill) is a ``RunError`` naming the component,
its pid and the signal or exit code.  The child is reaped by :meth:`close`,
by a finaliser when the proxy is collected or the interpreter exits, and it
exits by itself when its end of the socket reads end-of-file (the parent
gone).  Log records of the child (the status policy's Warnings) are sent with
each reply and logged again in the parent under their own logger's name.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import tempfile
import weakref
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from pathlib import Path

from lbkan_fmu.errors import ConfigError, PlantTerminated, RunError

log = logging.getLogger("plants.ssp.instance_process")

#: What the proxy reports to the compiled loop (:meth:`InstanceProcess.component_unfit`).
UNFIT = ("in a process of its own (its FMU sets canBeInstantiatedOnlyOncePerProcess and another component "
         "shares it); the compiled loop cannot call into another process")
#: Seconds given to a child to close its FMU before it is killed.
CLOSE_TIMEOUT = 10.0
_ERRORS = {"config": ConfigError, "run": RunError, "runtime": RuntimeError}


def _reap(proc: subprocess.Popen, conn: Connection) -> None:
    """Ask the child to close (if it still listens), then make sure it is gone and waited for."""
    try:
        if proc.poll() is None:
            try:
                conn.send(("close",))
                if conn.poll(CLOSE_TIMEOUT):
                    conn.recv()
            except (OSError, EOFError):
                pass
            try:
                proc.wait(CLOSE_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    finally:
        conn.close()


class InstanceProcess:
    """An FMU component of an SSP system run by an :class:`~plants.fmu.plant.FMUPlant` in a child process.

    Parameters
    ----------
    name : str
        The component's dotted name in the system (named in every error).
    path : path-like
        Its ``.fmu`` file.
    inputs, states, drift : sequence of str
        As :class:`~plants.fmu.plant.FMUPlant` takes them (the inputs the system feeds, the states read, the
        drift outputs or None).
    options : plants.fmu.options.FMUPlantOptions
        Co-simulation only (``kind = "cs"``); its ``observe`` outputs come back with every step.

    Attributes
    ----------
    pid : int
        The child's process id (``!= os.getpid()``).
    path, kind, fmi_version, model_identifier, input_names, output_names, observe_names, x0_default
        The child's :class:`~plants.fmu.plant.FMUPlant`'s.
    """

    def __init__(self, name: str, path, inputs, states, drift, options):
        self.name, self.path = name, Path(path)
        if options.kind != "cs":
            raise ConfigError(f"SSP component {name!r} ({self.path.name}): a component in a process of its own "
                              "runs co-simulation only")
        self._closed, self._dead = False, ""
        self._obs_t, self._obs = None, []
        self._events: list[float] = []
        mine, theirs = Pipe(duplex=True)
        root = str(Path(__file__).resolve().parents[2])      # the folder holding the package `plants`
        env = dict(os.environ, TMPDIR=tempfile.gettempdir(),
                   PYTHONPATH=os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])]))
        fd = theirs.fileno()
        code = f"from plants.ssp.instance_process import serve; serve({fd})"
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(fd,), env=env,
                                          stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self._conn = mine
        self.pid = self._proc.pid
        self._finalizer = weakref.finalize(self, _reap, self._proc, mine)
        level = logging.getLogger("plants").getEffectiveLevel()
        try:
            attrs = self._call("open", "building it", self.path, tuple(inputs), tuple(states),
                               None if drift is None else tuple(drift), options, level)
        except BaseException:
            self.close()
            raise
        for key, value in attrs.items():
            setattr(self, key, value)
        log.info("SSP component %r (%s) runs in process %d", name, self.path.name, self.pid)

    # ------------------------------------------------------------ one request, one reply

    def _call(self, op: str, when: str, *args):
        """Send ``(op, *args)``, wait for the reply; its log records logged here, its error raised here."""
        if self._dead:
            raise RunError(self._dead)
        if self._closed:
            raise RuntimeError(f"SSP component {self.name!r} ({self.path.name}): {op}() after close()")
        try:
            self._conn.send((op, *args))
            reply = self._conn.recv()
        except (EOFError, OSError):
            raise RunError(self._died(when)) from None
        for logger, level, text in reply[-1]:
            logging.getLogger(logger).log(level, "%s", text)
        tag = reply[0]
        if tag == "ok":
            return reply[1]
        who = f"SSP component {self.name!r}"
        if tag == "terminated":
            exc = PlantTerminated(reply[1], f"{who}: {reply[2]}")
            exc.state = reply[3]
            raise exc
        raise _ERRORS.get(tag, RuntimeError)(f"{who}: {reply[1]}")

    def _died(self, when: str) -> str:
        """The one line of a child gone (waited for: no zombie); later calls raise it again."""
        try:
            code = self._proc.wait(CLOSE_TIMEOUT)
        except subprocess.TimeoutExpired:       # the pipe broke but the child lives: end it
            self._proc.kill()
            code = self._proc.wait()
        how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with code {code}"
        self._dead = (f"SSP component {self.name!r} ({self.path.name}): its process (pid {self.pid}) {how} while "
                      f"{when}")
        return self._dead

    # ------------------------------------------------------------ what the SSP master calls

    def reset(self, x0=None):
        """:meth:`FMUPlant.reset` in the child: the initial states (a new array, shape (n,))."""
        y, obs = self._call("reset", "resetting it", x0)
        self._obs_t, self._obs = self.t0, obs
        return y

    def step(self, t: float, h: float, u):
        """:meth:`FMUPlant.step` in the child, ``t`` to ``t + h``; the states (shape (n,)) and, kept for
        :meth:`observed` at ``t + h``, the extra outputs, in one round trip."""
        y, obs = self._call("step", f"stepping at t={t:g}", t, h, u)
        self._obs_t, self._obs = t + h, obs
        return y

    def observed(self, t: float):
        """The extra outputs at ``t``: those the last reset or step brought back, else asked of the child."""
        if t == self._obs_t:
            return self._obs
        return self._call("observed", f"reading its outputs at t={t:g}", t)

    def drift(self, y=None):
        """:meth:`FMUPlant.drift` in the child (``y`` ignored, as there)."""
        return self._call("drift", "reading its drift")

    @property
    def event_times(self) -> list[float]:
        """The child's :attr:`FMUPlant.event_times` (kept after :meth:`close`)."""
        if not (self._closed or self._dead):
            self._events = self._call("event_times", "reading its event times")
        return list(self._events)

    def component_unfit(self) -> str:
        """Why the compiled system loop cannot step this component (:mod:`plants.ssp.system_kernels`)."""
        return f"SSP component {self.name!r} ({self.path.name}): {UNFIT}"

    compiled_unfit = component_unfit

    def close(self) -> None:
        """Close the child's FMU and reap the child (killed after :data:`CLOSE_TIMEOUT` s); idempotent."""
        if self._closed:
            return
        if not self._dead:
            try:
                self._events = self._call("event_times", "closing it")
            except (RunError, RuntimeError):
                pass
        self._closed = True
        self._finalizer()

    @property
    def running(self) -> bool:
        """Whether the child process is still alive (False once reaped)."""
        return self._proc.poll() is None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ------------------------------------------------------------ the child


class _Records(logging.Handler):
    """The child's log records, sent with the next reply."""

    def __init__(self):
        super().__init__()
        self.records: list[tuple[str, int, str]] = []

    def emit(self, record):
        self.records.append((record.name, record.levelno, record.getMessage()))

    def take(self) -> list:
        out, self.records = self.records, []
        return out


def _answer(plant, op: str, args):
    """The value of one request on the child's FMUPlant."""
    if op == "step":
        t, h, u = args
        y = plant.step(t, h, u)
        return y, plant.observed(t + h) if plant.observe_names else []
    if op == "reset":
        y = plant.reset(args[0])
        return y, plant.observed(plant.t0) if plant.observe_names else []
    if op == "observed":
        return plant.observed(args[0])
    if op == "event_times":
        return plant.event_times
    if op == "drift":
        return plant.drift()
    raise RuntimeError(f"unknown request {op!r}")


def _reply(conn: Connection, records: _Records, fn) -> None:
    """Run ``fn()`` and send its value, or its error as the parent re-raises it."""
    from lbkan_fmu.errors import LbkanError

    try:
        out = ("ok", fn())
    except PlantTerminated as exc:
        out = ("terminated", exc.t, exc.reason, getattr(exc, "state", None))
    except ConfigError as exc:
        out = ("config", str(exc))
    except LbkanError as exc:
        out = ("run", str(exc))
    except Exception as exc:       # a bug or a misuse (step before reset): its type and line
        out = ("runtime", f"{type(exc).__name__}: {exc}")
    conn.send((*out, records.take()))


def serve(fd: int) -> None:
    """The child's loop: build the FMUPlant, answer requests until ``close`` or end-of-file, close it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    records = _Records()
    root = logging.getLogger()
    root.addHandler(records)
    plant = None
    try:
        request = conn.recv()
        _, path, inputs, states, drift, options, level = request
        root.setLevel(level)

        def build():
            nonlocal plant
            from plants.fmu.plant import FMUPlant
            plant = FMUPlant(path, inputs, states, drift, options)
            return {k: getattr(plant, k) for k in ("kind", "fmi_version", "model_identifier", "input_names",
                                                   "output_names", "drift_names", "observe_names", "x0_default",
                                                   "t0")}
        _reply(conn, records, build)
        while plant is not None:
            try:
                op, *args = conn.recv()
            except (EOFError, OSError):     # the parent is gone
                break
            if op == "close":
                _reply(conn, records, plant.close)
                break
            _reply(conn, records, lambda: _answer(plant, op, args))
    except (EOFError, OSError):
        pass
    finally:
        if plant is not None:
            plant.close()
        conn.close()
