"""The README's ten-minute tour, run as it is written.

The commands are read from README.md (the code block after the ``<!-- tour`` marker), so the README
and this test cannot drift apart: each line runs in order, by bash, in a temporary folder holding a
copy of ``scenarios/`` (the tour writes ``results/`` and ``fmus-build/`` there) and ``Reference-FMUs``
(a link to the Modelica Reference FMUs), with ``lbkan-fmu`` this tree's CLI.  Every command must exit
0 and print what the README's line says it shows.  The Reference FMUs are taken from
``$LBKAN_FMU_DIR``, else ``../shared/fmus/reference-fmus`` beside the repository; with neither, the
tour is skipped naming both.  ``LBKAN_FMU_DIR`` itself is not passed on: the tour names the folder
with ``--fmu-dir`` (the variable would also redirect the project's own scenarios' FMUs).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fmu_access import reference_fmus

ROOT = Path(__file__).resolve().parents[1]


def tour_commands(readme: str) -> list[str]:
    """The shell commands of the tour block: one per line, comments after ``#`` dropped."""
    marker = readme.index("<!-- tour")
    block = re.search(r"```bash\n(.*?)```", readme[marker:], re.S)
    assert block, "README.md: no ```bash block after the tour marker"
    commands = []
    for line in block.group(1).splitlines():
        words = shlex.split(line, comments=True)
        if words:
            commands.append(shlex.join(words))
    return commands


#: What each step must print (a word of its one-line "what it shows"), by the command's start.
EXPECTED = {
    "lbkan-fmu run --duration": "rms_f",
    "lbkan-fmu plot": "error_norm.png",
    "lbkan-fmu fmu build": "rigid_body_fmi2",
    "lbkan-fmu compare": "lqr",
    "lbkan-fmu sweep": "summary.csv",
    "lbkan-fmu run scenarios/reference-fmus": "StateSpace.fmu",
    "lbkan-fmu fmu export": "Controller.fmu",
    "lbkan-fmu reproduce": "Table I",
}


def test_tour_commands_are_the_readmes():
    """The tour has the seven steps the README promises, each one ``lbkan-fmu`` command with short settings."""
    commands = tour_commands((ROOT / "README.md").read_text(encoding="utf-8"))
    assert [c.split()[1] for c in commands] == ["run", "plot", "fmu", "compare", "sweep", "run", "fmu", "reproduce"]
    assert all(c.startswith("lbkan-fmu ") for c in commands)
    for c in commands:
        if c.split()[1] in ("run", "compare", "sweep") and "reference-fmus" not in c:
            assert "--duration 10" in c, c
        if c.split()[1] in ("compare", "sweep"):
            assert "--runs 2" in c, c
    assert "--quick" in commands[-1]
    assert sorted(EXPECTED) == sorted(next(k for k in EXPECTED if c.startswith(k)) for c in commands)


def test_tour_runs(tmp_path):
    """Every command of the tour exits 0 in a fresh folder and prints what its line says."""
    found = reference_fmus("fmi3/StateSpace.fmu")
    if found.folder is None:
        pytest.skip(f"the tour's third-party step: {found.reason}")
    fmu_dir = found.folder
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    (tmp_path / "Reference-FMUs").symlink_to(fmu_dir.resolve(), target_is_directory=True)
    env = {**{k: v for k, v in os.environ.items() if k != "LBKAN_FMU_DIR"},
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    # lbkan-fmu is this tree's CLI whatever the PATH holds (an installed copy may be another tree's).
    prelude = f'lbkan-fmu() {{ {shlex.quote(sys.executable)} -m cosim.cli "$@"; }}\n'
    for command in tour_commands((ROOT / "README.md").read_text(encoding="utf-8")):
        proc = subprocess.run(["bash", "-c", prelude + command], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{command}\nexit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
        expected = next(v for k, v in EXPECTED.items() if command.startswith(k))
        assert expected in proc.stdout + proc.stderr, f"{command}: {expected!r} not in its output:\n{proc.stdout[-2000:]}"
    assert (tmp_path / "results/tour/compare/summary.csv").is_file()
    assert (tmp_path / "results/tour/reproduce/table1.md").is_file()
    assert (tmp_path / "results/tour/Controller.fmu").is_file()
