"""One exception hierarchy for the whole project.

Every error a user can provoke subclasses a built-in (``ValueError`` for bad
input, ``RuntimeError`` for a run that failed), in the manner of
python-control, so callers may catch either the project's class or the
built-in.  ``plants`` and ``cosim`` raise these; the CLI maps them to exit
codes (configuration error -> 2, run failure -> 1).
"""

from __future__ import annotations


class LbkanError(Exception):
    """Root of every error raised on purpose by lbkan-fmu."""


class ConfigError(LbkanError, ValueError):
    """Bad input: a scenario value, an argument, a file that cannot be used.

    The message is one line naming the file, field or variable and what was
    expected.
    """


def require(checks, prefix: str) -> None:
    """Raise ``ConfigError(f"{prefix}: {message}")`` for the first ``(ok, message)`` of ``checks`` not ok.

    A design's or a table's checks as one table of conditions and their one-line messages.
    """
    for ok, message in checks:
        if not ok:
            raise ConfigError(f"{prefix}: {message}")


class RunError(LbkanError, RuntimeError):
    """A run could not complete: a plant error, a crash, divergence."""


class PlantTerminated(LbkanError):
    """The plant ended the simulation (e.g. FMI ``Discard`` from ``doStep``).

    Not an error of the user or of lbkan-fmu: the master stops cleanly, keeps
    what was recorded and marks the run as *terminated* (as opposed to
    *truncated*, reaching the master's end time).

    Parameters
    ----------
    t : float
        The last time the plant reached successfully.
    reason : str
        Why the plant ended.
    """

    def __init__(self, t: float, reason: str):
        super().__init__(f"plant terminated at t={t:g}: {reason}")
        self.t = t
        self.reason = reason


class DivergenceError(RunError):
    """The closed loop produced a NaN or infinite state or input."""
