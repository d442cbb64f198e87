"""The rivals × scenarios table of the docs' results page (docs/results/rivals.md), from compare runs.

Runs ``lbkan-fmu compare`` with every rival (``--controllers`` below) on four scenarios and prints
one Markdown table of the per-controller means over the runs, with the commands it ran:

* ``paper``: the paper scenario (``scenarios/paper.toml``);
* ``step_load``: a set-point step under a constant load (``scenarios/step_load.toml``);
* ``rigid_body``: the project's rigid-body FMU (``scenarios/rigid_body.toml``; the FMU is built into
  ``fmus-build/`` beside the scenarios first when it is not there, ``python -m fmus``);
* ``statespace``: the Reference FMU StateSpace (``scenarios/statespace.toml``), rebuilt with its two
  defects fixed into ``OUT/statespace-fmu`` (:mod:`fmus.statespace_fixed`) from ``--reference-fmus``
  (default ``$LBKAN_FMU_DIR``; the folder holding ``fmi3/StateSpace.fmu`` of the Modelica Reference FMUs).

Columns: rms_e; steady error (max |e_i| over t ≥ steady_from); overshoot (%, step references only);
control effort ∫‖u‖² dt; rms_f (where the plant gives its drift).  A scenario whose folder in
``--out`` already holds a finished batch of the same runs is read, not run again (``--resume``).

Usage: ``python benchmarks/rivals_table.py [--runs 3] [--workers 2] [--out results/rivals] [--reference-fmus DIR]
[--scenarios paper,step_load,rigid_body,statespace]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = "lbkan,lqr,lqi,pid,place,gain_scheduled,hinf,mrac"
SCENARIOS = {"paper": "scenarios/paper.toml", "step_load": "scenarios/step_load.toml",
             "rigid_body": "scenarios/rigid_body.toml", "statespace": "scenarios/statespace.toml"}
#: (column heading, summary.json key without its ``_mean``, format)
COLUMNS = (("rms_e", "rms_e", "{:.4f}"), ("steady error", "steady_error", "{:.4g}"),
           ("overshoot %", "overshoot", "{:.1f}"), ("effort ∫‖u‖²dt", "control_effort", "{:.4g}"),
           ("rms_f", "rms_f", "{:.4f}"))


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def prepare(name: str, out: Path, reference_fmus: Path) -> list[str]:
    """Extra ``compare`` arguments for scenario ``name``, making the FMU it needs first."""
    if name == "rigid_body":
        build = ROOT / "fmus-build"
        if not (build / "rigid_body_fmi2.fmu").exists():
            subprocess.run([sys.executable, "-m", "fmus", str(build), "rigid_body_fmi2"], cwd=ROOT, check=True)
        return []
    if name == "statespace":
        from fmus.statespace_fixed import build_fixed_statespace

        fixed = out / "statespace-fmu"
        if not (fixed / "fmi3" / "StateSpace.fmu").exists():
            if reference_fmus is None:
                raise SystemExit("rivals_table: the statespace scenario needs the Reference FMUs: give "
                                 "--reference-fmus DIR or set LBKAN_FMU_DIR (DIR/fmi3/StateSpace.fmu)")
            build_fixed_statespace(reference_fmus / "fmi3" / "StateSpace.fmu", fixed)
        return ["--fmu-dir", str(fixed)]
    return []


def table(rows: dict[str, list[dict]]) -> str:
    """The Markdown table: one row per (scenario, controller), means over the runs (n/a: not defined)."""
    head = "| scenario | controller | runs | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (3 + len(COLUMNS))]
    for name, ctrls in rows.items():
        for c in ctrls:
            cells = []
            for _, key, fmt in COLUMNS:
                v = c.get(f"{key}_mean")
                cells.append("n/a" if v is None else fmt.format(v))
            lines.append(f"| {name} | {c['controller']} | {c['completed']}/{c['runs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "rivals")
    ap.add_argument("--reference-fmus", type=Path,
                    default=Path(os.environ["LBKAN_FMU_DIR"]) if os.environ.get("LBKAN_FMU_DIR") else None)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--controllers", default=CONTROLLERS)
    args = ap.parse_args()
    rows, commands = {}, []
    for name in args.scenarios.split(","):
        folder = args.out / name
        extra = prepare(name, args.out, args.reference_fmus)
        cmd = ["compare", SCENARIOS[name], "--runs", str(args.runs), "--controllers", args.controllers,
               "--workers", str(args.workers), "--out", str(folder), *extra]
        if (folder / "manifest.json").exists():
            cmd.append("--resume")
        commands.append("lbkan-fmu " + " ".join(cmd))
        subprocess.run(_cli(*cmd), cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        rows[name] = json.loads((folder / "summary.json").read_text())["controllers"]
    print(table(rows))
    print()
    print("commands (run from the clone's root):")
    for c in commands:
        print("  " + c)


if __name__ == "__main__":
    main()
