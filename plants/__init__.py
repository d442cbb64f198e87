"""Plant models behind one contract (see :mod:`plants.protocol`).

``plants`` never imports ``cosim``; the FMU adapter (and fmpy) load on first
use of ``plants.FMUPlant``, the linear plant on first use of ``plants.LinearPlant``,
so importing the package stays cheap.
"""

from plants.protocol import Plant, check_plant
from plants.four_state import FourStatePlant

__all__ = ["Plant", "check_plant", "FourStatePlant", "LinearPlant", "FMUPlant"]


def __getattr__(name):
    if name == "FMUPlant":
        from plants.fmu.plant import FMUPlant

        return FMUPlant
    if name == "LinearPlant":
        from plants.linear import LinearPlant

        return LinearPlant
    raise AttributeError(f"module 'plants' has no attribute {name!r}")
