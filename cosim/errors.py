"""The exception hierarchy, as seen from ``cosim`` (defined once, in :mod:`lbkan_fmu.errors`)."""

from lbkan_fmu.errors import ConfigError, DivergenceError, LbkanError, PlantTerminated, RunError

__all__ = ["ConfigError", "DivergenceError", "LbkanError", "PlantTerminated", "RunError", "UsageError"]


class UsageError(ConfigError):
    """A command-line argument is wrong (exit code 2, like every configuration error)."""
