"""Plant models behind one contract (see :mod:`plants.protocol`).

``plants`` never imports ``cosim``; heavy modules (the FMU adapter) load on
first use so that importing the package stays cheap.
"""

from plants.protocol import Plant, check_plant
from plants.four_state import FourStatePlant

__all__ = ["Plant", "check_plant", "FourStatePlant"]
