"""The project's own FMUs: C sources (``fmus/src``) and how to build them.

>>> from fmus import build_all
>>> paths = build_all(Path("/tmp/lbkan-fmus"))     # {"four_state_fmi2": Path(...fmu), ...}

See ``fmus/README.md`` for the models, their variables and value references.
"""

from .build_fmus import FMU_NAMES, build_all, build_fmu

__all__ = ["FMU_NAMES", "build_all", "build_fmu"]
