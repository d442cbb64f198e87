"""The project's own FMUs: C sources (``fmus/src``) and how to build them.

>>> from fmus import build_all
>>> paths = build_all(Path("/tmp/lbkan-fmus"))     # {"four_state_fmi2": Path(...fmu), ...}

See ``fmus/README.md`` for the models, their variables and value references.

The builder is imported at the first use of these names, not with the
package: a run of the built-in arm reads only :mod:`fmus.models` (its
parameters), and the builder brings ``xml``, ``zipfile`` and ``subprocess``.
"""

__all__ = ["FMU_NAMES", "build_all", "build_fmu"]


def __getattr__(name: str):
    if name in __all__:
        from . import build_fmus
        return getattr(build_fmus, name)
    raise AttributeError(f"module 'fmus' has no attribute {name!r}")
