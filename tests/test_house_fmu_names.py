"""Names say what a module holds (issue 30, point 5): no two modules of one basename in different packages.

``docs/design/architecture.md`` ("Names say what a module holds") states the
scheme; a basename shared by modules of different packages is a confusion
(``fmus/description.py`` wrote descriptions, ``plants/fmu/description.py``
reads them) unless it is listed in :data:`SHARED` with the reason the two
belong to one name.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lbkan_fmu", "plants", "fmus", "cosim")

#: basename -> (the modules that share it, why one name fits them).
SHARED = {
    "plant.py": ({"cosim/config/plant.py", "plants/fmu/plant.py"},
                 "cosim/config/<table>.py is named for the scenario table it reads ([plant]); the other is the FMU "
                 "as a plant"),
    "reference.py": ({"cosim/config/reference.py", "cosim/loop/reference.py"},
                     "the [reference] table, and the reference signal the loop draws from it"),
    "sweep.py": ({"cosim/config/sweep.py", "cosim/studies/sweep.py"},
                 "the [sweep] table (axes, run ids), and the study that runs it"),
    "protocol.py": ({"lbkan_fmu/protocol.py", "plants/protocol.py"},
                    "each package's contract: the Controller's in lbkan_fmu, the Plant's in plants"),
    "errors.py": ({"lbkan_fmu/errors.py", "cosim/errors.py"},
                  "cosim.errors is lbkan_fmu.errors as cosim sees it (the same classes, + UsageError)"),
    "disturbance.py": ({"cosim/config/disturbance.py", "plants/disturbance.py"},
                       "the [disturbance] table, and the d(t) the plants evaluate at their stage times"),
    "mechanical.py": ({"cosim/config/mechanical.py", "lbkan_fmu/mechanical.py"},
                      "the mechanical (order-2) tables ([plant.arm], [controller.computed_torque], "
                      "[controller.pd_ff]), and the controllers they configure"),
    "controller.py": ({"lbkan_fmu/controller.py", "lbkan_fmu/linear/controller.py"},
                      "the controller of each family in its own package: the Lyapunov-based one, the linear rivals"),
}


def basenames() -> dict[str, set[str]]:
    """``basename -> {paths relative to the root}`` of every module of the four packages."""
    found: dict[str, set[str]] = defaultdict(set)
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            if "__pycache__" not in path.parts and path.name not in ("__init__.py", "__main__.py"):
                found[path.name].add(path.relative_to(ROOT).as_posix())
    return found


def test_no_basename_is_shared_by_two_packages_unless_listed_with_why():
    shared = {name: paths for name, paths in basenames().items() if len(paths) > 1}
    unlisted = {name: sorted(paths) for name, paths in shared.items()
                if name not in SHARED or paths != SHARED[name][0]}
    assert not unlisted, f"modules of one basename in different packages (rename, or list with why): {unlisted}"


def test_every_listed_pair_still_exists():
    # a pair that no longer shares its name is taken off the list, so the list stays the truth
    found = basenames()
    stale = sorted(name for name, (paths, _) in SHARED.items() if found.get(name) != paths)
    assert not stale, f"SHARED lists names no longer shared as listed: {stale}"


def test_the_renamed_confusions_are_gone():
    found = basenames()
    assert found["description.py"] == {"plants/fmu/description.py"}      # the reader; the writer is write_description
    assert found["build.py"] == {"cosim/run/build.py"}                    # the composition root only
    assert "export.py" not in found and "fmu_controller.py" not in found
