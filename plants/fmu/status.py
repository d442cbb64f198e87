"""The FMU plant's status policy, log and FMU-state snapshots, as mixins of :class:`plants.fmu.plant.FMUPlant`.

:class:`StatusPolicy` turns a non-OK status into the plant's outcome: Warning
is logged, Discard and Terminate inside a run end it cleanly
(:class:`~lbkan_fmu.errors.PlantTerminated` at the last successful time),
Error and Fatal end it as a :class:`~lbkan_fmu.errors.RunError`; the FMU's
messages go to the logger ``plants.fmu.plant`` and the run's log file.  Its
public methods are what the rest of the plant and the compiled loops call:
:meth:`~StatusPolicy.on_status` for a status of a Python call,
:meth:`~StatusPolicy.kernel_warnings` and :meth:`~StatusPolicy.kernel_status`
for what a compiled loop reports, :meth:`~StatusPolicy.warn` and
:meth:`~StatusPolicy.note` for the plant's own lines.
:class:`StateSnapshots` is ``get_state`` / ``set_state`` / ``free_state``
(``canGetAndSetFMUstate``), what linearisation by finite differences needs.
Both use the plant's attributes (``path``, ``_b`` the binding, ``_spec``,
``_log_fh``, ...), set by :class:`~plants.fmu.plant.FMUPlant`.
"""

from __future__ import annotations

import logging
import math

from lbkan_fmu.errors import ConfigError, PlantTerminated, RunError
from plants.fmu import binding as fmi

# The plant's own logger: the messages read as the plant's wherever they are raised.
log = logging.getLogger("plants.fmu.plant")


class StatusPolicy:
    """Statuses and logging of an FMU plant (module docstring)."""

    def _on_fmu_log(self, status: int, category: str, message: str) -> None:
        label = fmi.LABELS.get(status, str(status))
        if status >= fmi.DISCARD:
            self._last_problem = message
        log.debug("FMU %s [%s] %s: %s", self.path.name, label, category, message)
        if self._log_fh is not None:
            self._log_fh.write(f"[{label}] {category}: {message}\n")

    def note(self, text: str) -> None:
        """An informational line in the FMU log (observed String/Binary changes)."""
        log.info("FMU %s: %s", self.path.name, text)
        if self._log_fh is not None:
            self._log_fh.write(f"[Info] plants.fmu.plant: {text}\n")

    def warn(self, text: str) -> None:
        log.warning("FMU %s: %s", self.path, text)
        if self._log_fh is not None:
            self._log_fh.write(f"[Warning] plants.fmu.plant: {text}\n")

    def on_status(self, status: int, call: str, t: float, from_step: bool = False, in_run: bool = True) -> None:
        """Apply the status policy to a non-OK status of ``call`` at time ``t`` (returns on Warning).

        ``in_run`` False (set-up calls, FMU state): a Discard there is a failure, there is no run to end.
        """
        if status == fmi.WARNING:
            self.warn(f"{call} returned Warning at t={t:g}")
            return
        detail = f" ({self._last_problem})" if self._last_problem else ""
        if in_run and status in (fmi.DISCARD, fmi.TERMINATE):
            t_reached = self._b.last_successful_time() if from_step else None
            if t_reached is None or not math.isfinite(t_reached):
                t_reached = t
            what = "asked to terminate (terminateSimulation)" if status == fmi.TERMINATE else "returned Discard"
            # One time for the event, the time reached: the run's t_end and its last sample's.
            self.terminated(t_reached, f"{call} {what} at t={t_reached:g}{detail}")
        label = fmi.LABELS.get(status, f"status {status}")
        message = f"{call} returned {label} at t={t:g}{detail}"
        self._end(message, "fatal" if status == fmi.FATAL else "error")
        raise RunError(f"FMU {self.path}: {message}")

    def kernel_warnings(self, names, warn, n: int) -> None:
        """The first ``n`` Warnings a compiled loop noted, logged in order as the Python loop logs them.

        ``warn`` holds rows ``(call, t)``: the call's number in ``names`` (the FMI
        functions, :attr:`plants.fmu.compiled.CompiledFMU.names`) and its time.
        """
        for call, t in warn[:n]:
            self.on_status(fmi.WARNING, names[int(call)], t)

    def kernel_status(self, names, status: int, call: int, t: float, from_step: bool) -> None:
        """The policy on the status a compiled loop stopped at, ``call`` its number in ``names`` (raises)."""
        self.on_status(int(status), names[int(call)], float(t), from_step=bool(from_step))

    def _end(self, why: str, how: str) -> None:
        self._stepper = self._not_ready
        self._ended = why
        self._release(how)

    def terminated(self, t_reached: float, reason: str):
        """End the run cleanly at ``t_reached``: terminate, free, raise :class:`PlantTerminated`.

        The values the FMU reached are read first (:meth:`plants.fmu.ports.Ports.reached`): the
        exception's ``state`` (None when they could not be read), and what :meth:`drift` and
        :meth:`observed` return until the next :meth:`reset` (the master records them as the last sample).
        """
        reached = self._ports.reached(self._me) if self._ports is not None else None
        if reached is not None and self._state_map is not None:
            scale, offset = self._state_map
            reached = (scale * reached[0] + offset, scale * reached[1], reached[2])
        self._end(reason, "ok")
        self._final = None if reached is None else reached[1:]
        exc = PlantTerminated(t_reached, reason)
        exc.state = None if reached is None else reached[0]
        raise exc

    def abort(self, message: str):
        """End a run the FMU itself did not fail: terminate, free, raise :class:`RunError`."""
        self._end(message, "ok")
        raise RunError(f"FMU {self.path}: {message}")

    def check_setup(self, status: int, call: str, t: float) -> None:
        """Statuses outside a step: Discard there is a failure too (nothing to end cleanly)."""
        if status:
            self.on_status(status, call, t, in_run=False)


class StateSnapshots:
    """Snapshots of the whole FMU state (``canGetAndSetFMUstate``), for linearisation."""

    @property
    def can_get_set_state(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` for the interface in use."""
        return self._spec.can_get_set_state

    def _state_call(self, what: str):
        if not self._spec.can_get_set_state:
            raise ConfigError(f"FMU {self.path} does not support get/set FMU state (canGetAndSetFMUstate is "
                              f"false for {self.kind}); {what} needs it, e.g. for linearisation by finite "
                              "differences")
        if self._b is None or not (self._initialized or what == "free_state()"):
            # Only snapshots of a running FMU: restoring one keeps the plant's own view (initialised,
            # the step closure armed) true.
            raise RuntimeError(f"FMUPlant {self.path.name}: {what} needs a running FMU (call reset())")
        return self._b

    def get_state(self):
        """Snapshot the whole FMU state; an opaque handle for :meth:`set_state` / :meth:`free_state`."""
        b = self._state_call("get_state()")
        s, state = b.get_fmu_state()
        self.check_setup(s, b.name("get_state"), math.nan)
        return state

    def set_state(self, state) -> None:
        """Restore a snapshot taken by :meth:`get_state` on this plant."""
        b = self._state_call("set_state()")
        self.check_setup(b.set_fmu_state(state), b.name("set_state"), math.nan)
        if self._me is not None:    # the solver keeps x on the Python side
            self._me.refresh()

    def free_state(self, state) -> None:
        """Free a snapshot (a no-op once the instance is gone: freeing it freed the snapshots)."""
        if self._b is None or not state:
            return
        b = self._state_call("free_state()")
        self.check_setup(b.free_fmu_state(state), b.name("free_state"), math.nan)
