"""SSP system structures (several FMUs connected) as one plant.

:mod:`plants.ssp.ssd` reads an ``.ssp`` / ``.ssd`` into a frozen record;
:mod:`plants.ssp.order` finds the coupling order (direct feed-through) and
refuses algebraic loops; :mod:`plants.ssp.system` is the plant.
"""
