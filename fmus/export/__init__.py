"""The Lyapunov-based controller exported as a co-simulation FMU (FMI 2.0 / 3.0) from generated C.

>>> from fmus.export import ExportSpec, export_fmu
>>> export_fmu(ExportSpec.from_controller(ctrl, "2.0"), Path("Controller.fmu"))

:mod:`fmus.export.spec` (what is exported), :mod:`fmus.export.generate`
(header, descriptions, build script), :mod:`fmus.export.package_fmu` (staging,
compiling, zipping); the C sources are in ``fmus/export/c``.
"""

from .package_fmu import export_fmu
from .spec import ExportSpec

__all__ = ["ExportSpec", "export_fmu"]
