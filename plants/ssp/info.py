"""``lbkan-fmu fmu info system.ssp|.ssd``: the components, the connections and the Gauss–Seidel order."""

from __future__ import annotations

from pathlib import Path

from plants.fmu.description import read_description
from plants.ssp.order import check_loops, feedthrough, gauss_seidel_order
from plants.ssp.ssd import read_ssp
from plants.ssp.wiring import once_per_process_twins


def system_info(path) -> dict:
    """Summarise an SSP system without instantiating its FMUs.

    Returns
    -------
    dict
        ``file``, ``name``, ``ssp_version``, ``components`` (``name``,
        ``source``, ``implementation``, ``fmi_version``, ``interfaces``,
        ``parameters``, ``own_process``: a later instance of an FMU that can be
        instantiated only once per process, run in a child process), ``connectors`` of the system (``name``, ``kind``),
        ``connections`` (``source``, ``target``, ``factor``, ``offset``: the
        driven inputs resolved end to end) and ``order`` (the Gauss–Seidel
        order; an algebraic loop raises a ConfigError naming it).
    """
    s = read_ssp(path)
    try:
        mds = {c.name: read_description(c.fmu)[0] for c in s.components}
        links = [(c.source, c.target) for c in s.connections if c.source[0]]
        through = {n: feedthrough(md, {v.name for v in md.modelVariables if v.causality == "input"}, set())
                   for n, md in mds.items()}
        check_loops(s.file, links, through)
        order = gauss_seidel_order([c.name for c in s.components], links, through)
        own = once_per_process_twins(s.components, mds)
        return {
            "file": str(path), "name": s.name, "ssp_version": s.version,
            "components": [{"name": c.name, "source": c.source, "implementation": c.implementation,
                            "fmi_version": mds[c.name].fmiVersion,
                            "interfaces": [k for k, i in (("cs", mds[c.name].coSimulation),
                                                          ("me", mds[c.name].modelExchange)) if i is not None],
                            "parameters": {k: v for k, (v, _) in c.parameters.items()},
                            "own_process": c.name in own} for c in s.components],
            "connectors": [{"name": c.name, "kind": c.kind} for c in s.connectors],
            "connections": [{"source": ".".join(p for p in c.source if p), "target": ".".join(c.target),
                             "factor": c.factor, "offset": c.offset} for c in (*s.connections, *s.outputs)],
            "order": order,
        }
    finally:
        s.close()


def format_system_info(info: dict) -> str:
    """A terminal rendering of :func:`system_info`."""
    lines = [info["file"], f"  SSP {info['ssp_version']}  system {info['name']!s}", "", "  components:"]
    for c in info["components"]:
        params = ", ".join(f"{k}={v}" for k, v in c["parameters"].items())
        lines.append(f"    {c['name']:16s} {Path(c['source']).name}  FMI {c['fmi_version']}  "
                     f"{'/'.join(c['interfaces'])} (asked: {c['implementation']})" + (f"  {params}" if params else "")
                     + ("  [own process: its FMU allows one instance per process]" if c.get("own_process") else ""))
    if info["connectors"]:
        lines.append("  system connectors: " + ", ".join(f"{c['name']} ({c['kind']})" for c in info["connectors"]))
    lines += ["", "  connections:"]
    for c in info["connections"]:
        mapped = "" if (c["factor"], c["offset"]) == (1.0, 0.0) else f"   (y = {c['factor']:g}·x + {c['offset']:g})"
        lines.append(f"    {c['source'] or '(system)'} -> {c['target'] or '(system)'}{mapped}")
    lines += ["", "  Gauss-Seidel order: " + " -> ".join(info["order"])]
    return "\n".join(lines)
