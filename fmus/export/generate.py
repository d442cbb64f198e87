"""Generate the exported controller's ``model_config.h``, ``modelDescription.xml``,
``buildDescription.xml`` and ``build.sh`` from one :class:`~fmus.export.spec.ExportSpec`.

The C code itself is fixed (``fmus/export/c`` and the shared wrappers of
``fmus/src/common``); the header carries everything that varies: sizes,
the network's architecture, the design step, the gain defaults and ``θ̂(0)``,
every number as a C99 hexadecimal literal so it is compiled bit for bit.
"""

from __future__ import annotations

import shlex
import xml.etree.ElementTree as ET

import numpy as np

from fmus.build_fmus import CFLAGS, LIBS
from fmus.write_description import LOG_CATEGORIES, serialize, build_description_xml
from fmus.models import COMMON_SOURCES
from lbkan_fmu.networks.base import KIND_DNN, KIND_KAN, KIND_LSTM

from .spec import GROUPS, N_GROUPS, NETWORK_SOURCES, ExportSpec

GENERATION_TOOL = "lbkan-fmu fmu export"
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}


def sources(spec: ExportSpec) -> tuple[str, ...]:
    """Files under ``sources/`` (C and headers), relative; ``common/*`` come from ``fmus/src``."""
    wrapper = ("common/fmi2_wrapper.c",) if spec.fmi_major == 2 else ("common/fmi3_wrapper.c", "common/fmi3_stubs.c")
    return (*COMMON_SOURCES, *wrapper, "common/model_config.h", "controller/controller.h", "controller/net.h",
            "controller/controller.c", "controller/variables.c", f"controller/{NETWORK_SOURCES[spec.network.kind]}",
            "controller/cs_stubs.c")


def c_files(spec: ExportSpec) -> list[str]:
    return [f for f in sources(spec) if f.endswith(".c")]


def argv_for(files, cc: list[str], include: str, output: str) -> list[str]:
    """The compiler command line of the C ``files``, run from ``sources/`` (any generated FMU)."""
    return [*cc, *CFLAGS, "-I", include, *files, "-o", output, *LIBS]


def compile_argv(spec: ExportSpec, cc: list[str], include: str, output: str) -> list[str]:
    """The compiler command line, run from ``sources/`` (the export and ``build.sh`` share it)."""
    return argv_for(c_files(spec), cc, include, output)


def script_for(name: str, argv: list[str]) -> str:
    """``sources/build.sh`` of the FMU ``name`` built by ``argv`` (:func:`argv_for`)."""
    line = " ".join(a if a.startswith(("${", '"')) else shlex.quote(a) for a in argv)
    return (f"#!/bin/sh\n# Rebuild {name} from these sources (no other dependency than a C99 compiler\n"
            f"# and libm): sh build.sh [OUTPUT]   (default OUTPUT: ./{name}.<so|dylib>; CC picks the compiler)\n"
            "set -e\ncd \"$(dirname \"$0\")\"\n"
            f"case \"$(uname -s)\" in Darwin) ext=dylib ;; *) ext=so ;; esac\nout=${{1:-{name}.$ext}}\n"
            f"{line}\necho \"built $out\"\n")


def build_script(spec: ExportSpec) -> str:
    """``sources/build.sh``: rebuild the binary on another machine, needing only a C99 compiler."""
    return script_for(spec.name, compile_argv(spec, ["${CC:-cc}"], "include", '"$out"'))


def _c(v) -> str:
    """A C99 double literal, bit for bit (infinities through math.h)."""
    v = float(v)
    return "INFINITY" if v == np.inf else "(-INFINITY)" if v == -np.inf else v.hex()


def hex_list(values) -> str:
    """``values`` (any shape, flattened) as comma-separated C99 literals, bit for bit."""
    return ", ".join(_c(v) for v in np.ravel(values))


def _actuation_defines(spec: ExportSpec) -> list[tuple[str, object]]:
    """The map's kind and ``B⁻¹`` (compiled in), the start values of the limits, scales and offsets."""
    p = spec.actuation.params
    out = [("MAP_MODE", int(p.mode)), ("FREEZE_START", int(p.freeze)),
           ("U_MIN_VALUES", hex_list(p.lo)), ("U_MAX_VALUES", hex_list(p.hi)),
           ("INPUT_SCALE_VALUES", hex_list(p.scale)), ("INPUT_OFFSET_VALUES", hex_list(p.offset)),
           ("STATE_SCALE_VALUES", hex_list(spec.state_scale)), ("STATE_OFFSET_VALUES", hex_list(spec.state_offset))]
    if spec.full_map:
        out.append(("BINV_VALUES", hex_list(p.binv)))
    return out


def _ints(values) -> str:
    return ", ".join(str(int(v)) for v in values)


def _network_defines(spec: ExportSpec) -> list[tuple[str, object]]:
    net = spec.network
    ip, fp = net.packed()
    if net.kind == KIND_KAN:
        from lbkan_fmu.networks.kan_kernels import kan_work_size

        slot = 3 + 2 * (net.spline_order + 1)
        cache = sum(net.widths[:-1]) * slot
        return [("N_WORK", kan_work_size(ip)), ("N_G", 1), ("NET_SPARSE", 1),
                ("KAN_L", net.n_layers), ("KAN_G", net.grid_size), ("KAN_K", net.spline_order),
                ("KAN_WIDTHS", _ints(net.widths)), ("KAN_GRID_LO", hex_list(fp[0::2])),
                ("KAN_GRID_H", hex_list(fp[1::2])),
                ("KAN_CACHE", cache), ("KAN_DELTA", cache + sum(net.widths)),
                ("KAN_WIDEST", max(net.widths[1:]))]
    if net.kind == KIND_DNN:
        from lbkan_fmu.networks.dnn_kernels import dnn_work_size

        return [("N_WORK", dnn_work_size(ip)), ("N_G", net.num_params), ("NET_SPARSE", 0),
                ("DNN_L", net.n_layers), ("DNN_WIDTHS", _ints(net.widths)), ("DNN_WIDEST", max(net.widths))]
    assert net.kind == KIND_LSTM
    from lbkan_fmu.networks.lstm_kernels import lstm_work_size

    return [("N_WORK", lstm_work_size(ip)), ("N_G", net.num_params), ("NET_SPARSE", 0),
            ("LSTM_N", net.n), ("LSTM_U", net.units)]


#: The fields of ``ModelState`` (``fmus/export/c/controller.h``) not named as their variable.
C_FIELDS = {"freeze_saturated": "freeze", "input_matrix_inverse": "binv"}
_C_KINDS = {"independent": "K_TIME", "input": "K_INPUT", "output": "K_OUTPUT", "local": "K_LOCAL"}


def _c_kind(v) -> str:
    """The ``K_*`` of ``variables.c``: the causality, a parameter split by its variability."""
    return _C_KINDS.get(v.causality) or ("K_PARAM" if v.variability == "tunable" else "K_FIXED")


def _group_row(v) -> str:
    """One row of ``GROUPS``: ``{name, kind, size, offset, present, boolean}``; ``v`` None: an absent group."""
    if v is None:
        return "{ NULL, 0, 0, 0, 0, 0 }"
    field = C_FIELDS.get(v.name, v.name)
    return f'{{ "{v.name}", {_c_kind(v)}, {v.size}, offsetof(ModelState, {field}), 1, {int(v.boolean)} }}'


def group_rows(spec: ExportSpec) -> list[str]:
    """The rows of ``variables.c``'s ``GROUPS``, one per group ``0 … N_GROUPS - 1``.

    The variable of each group in :meth:`ExportSpec.variables`, so the C side
    answers for exactly the variables ``modelDescription.xml`` lists; a group
    absent from this export (``time`` in FMI 2.0, ``input_scale`` or
    ``input_matrix_inverse`` by the input map) has ``present = 0``.
    """
    by_group = {v.group: v for v in spec.variables()}
    return [f"/* {g}{'' if g in by_group else ', absent'} */ {_group_row(by_group.get(g))}" for g in range(N_GROUPS)]


def model_config_header(spec: ExportSpec) -> str:
    """``sources/common/model_config.h``."""
    g = spec.gains
    defines = [
        ("MODEL_IDENTIFIER", f'"{spec.name}"'),
        ("COMPONENT_HEADER", '"../controller/controller.h"'),
        ("COMPONENT_HAS_INTS", 0), ("COMPONENT_HAS_BOOLS", 1),
        ("INSTANTIATION_TOKEN", f'"{spec.token()}"'),
        ("MODEL_HAS_CS", 1), ("MODEL_HAS_ME", 0), ("FMI_MAJOR", spec.fmi_major),
        ("N_IN", spec.n), ("N_PARAMS", spec.network.num_params), ("VR_STARTS", _ints(spec.vr_starts())),
        ("N_RSTATE", max(1, spec.network.state_size)), ("NET_RECURRENT", int(spec.network.state_size > 0)),
        ("DESIGN_STEP", float(spec.step).hex()),
        ("K_E_START", float(g.k_e).hex()), ("K_S_START", float(g.k_s).hex()),
        ("GAMMA_START", float(g.gamma).hex()), ("THETA_BAR_START", float(g.theta_bar).hex()),
        *_network_defines(spec), *_actuation_defines(spec),
    ]
    lines = [f"/* Generated by {GENERATION_TOOL} for {spec.name}: do not edit. */",
             "#ifndef LBKAN_MODEL_CONFIG_H", "#define LBKAN_MODEL_CONFIG_H"]
    lines += [f"#define {k} {v}" for k, v in defines]
    lines.append("/* The variable groups: value reference = the group's start VR_STARTS[group] (+ i for element")
    lines.append(" * i = 1 ... of an array in FMI 2.0, whose scalars are named x[1] ... x[n]); fmus/export/spec.py")
    lines.append(" * GROUPS orders them, vr_starts allocates their references without overlap. */")
    names = [f"G_{name.upper()}" for name in GROUPS]
    lines.append(f"enum {{ {names[0]} = 0, {', '.join(names[1:])}, N_GROUPS }};")
    lines.append("/* variables.c's table of the variable groups (fmus/export/generate.py group_rows) */")
    lines.append("#define VARIABLE_GROUPS \\")
    lines += [f"    {row}, \\" for row in group_rows(spec)]
    lines[-1] = lines[-1].rstrip(", \\")
    lines.append("/* theta(0), " + str(spec.network.num_params) + " values */")
    lines.append("#define THETA0_VALUES \\")
    values = [float(v).hex() for v in spec.theta0]
    for k in range(0, len(values), 4):
        lines.append("    " + ", ".join(values[k:k + 4]) + ("," if k + 4 < len(values) else "") + " \\")
    lines[-1] = lines[-1].rstrip(" \\")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _xnum(v) -> str:
    """An XML Schema double (``INF``/``-INF`` spelled as XML wants them)."""
    v = float(v)
    return "INF" if v == np.inf else "-INF" if v == -np.inf else repr(v)


def _start(v, values) -> str:
    return " ".join("true" if s else "false" for s in values) if v.boolean else " ".join(_xnum(s) for s in values)


def _head(spec: ExportSpec, **attrs) -> ET.Element:
    description = (f"{spec.controller} adaptive controller (Lyapunov-based, docs/method.md §3), exported by lbkan-fmu; "
                   f"{spec.network.num_params} parameters, design step {spec.step:g} s")
    return ET.Element("fmiModelDescription", modelName=spec.name, description=description,
                      generationTool=GENERATION_TOOL, **attrs)


def log_categories(root: ET.Element) -> None:
    """The ``LogCategories`` of a generated FMU (Discard: e.g. a non-finite input's doStep, controller.c)."""
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", name=name, description=text)


def co_simulation_fmi2(root: ET.Element, name: str, files) -> None:
    """The FMI 2.0 ``CoSimulation`` element of a generated FMU ``name`` built from the C ``files``."""
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=name, canHandleVariableCommunicationStepSize="true",
                       canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    box = ET.SubElement(cs, "SourceFiles")
    for f in files:
        ET.SubElement(box, "File", name=f)


def _tail(spec: ExportSpec, root: ET.Element) -> None:
    log_categories(root)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stepSize=repr(float(spec.step)))


def _depends(spec: ExportSpec, v) -> list[tuple[str, bool]]:
    """The inputs an output depends on: ``(group, every element)``; else only the output's own element."""
    mixed = spec.full_map       # u = B⁻¹ v: each u_i (and its clip) depends on every v_j
    law = [("x", True), ("xd", False), ("xd_dot", False)]
    mapped = [("x", True), ("xd", mixed), ("xd_dot", mixed)]
    return {"u": mapped, "clipped": mapped, "v": law, "phi_hat": [("x", True)]}.get(v.name, [])


def model_description_fmi2(spec: ExportSpec) -> str:
    root = _head(spec, fmiVersion="2.0", guid=spec.token(), variableNamingConvention="structured",
                 numberOfEventIndicators="0")
    co_simulation_fmi2(root, spec.name, c_files(spec))
    _tail(spec, root)
    rows = spec.scalars()
    index = {(v.name, i): k + 1 for k, (v, i, _, _) in enumerate(rows)}
    mv = ET.SubElement(root, "ModelVariables")
    for v, i, name, vr in rows:
        attrs = {"name": name, "valueReference": str(vr), "description": v.description, "causality": v.causality,
                 "variability": v.variability}
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "local":
            attrs["initial"] = "calculated"
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typed = {"start": _start(v, v.start[i:i + 1])} if v.start else {}
        ET.SubElement(sv, "Boolean" if v.boolean else "Real", typed)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    initial = ET.SubElement(ms, "InitialUnknowns")
    for v, i, _, _ in rows:
        if v.causality == "output":
            deps = []
            for dep, every in _depends(spec, v):     # e.g. v_i: every x, and xd_i, xd_dot_i
                deps += [index[(dep, j)] for j in range(spec.n) if every or j == i]
            text = " ".join(str(d) for d in sorted(deps))
            ET.SubElement(outputs, "Unknown", index=str(index[(v.name, i)]), dependencies=text)
            ET.SubElement(initial, "Unknown", index=str(index[(v.name, i)]))   # at init: every known
    return serialize(root)


def model_description_fmi3(spec: ExportSpec) -> str:
    root = _head(spec, fmiVersion="3.0", instantiationToken=spec.token(), variableNamingConvention="structured")
    ET.SubElement(root, "CoSimulation", modelIdentifier=spec.name, canHandleVariableCommunicationStepSize="true",
                  canGetAndSetFMUState="true", canSerializeFMUState="true")
    _tail(spec, root)
    mv = ET.SubElement(root, "ModelVariables")
    starts = spec.vr_starts()
    vr = {v.name: str(starts[v.group]) for v in spec.variables()}
    for v in spec.variables():
        attrs = {"name": v.name, "valueReference": vr[v.name], "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "local":
            attrs["initial"] = "calculated"
        if v.start:
            attrs["start"] = _start(v, v.start)
        el = ET.SubElement(mv, "Boolean" if v.boolean else "Float64", attrs)
        for size in (v.cols, v.cols) if v.cols else (v.size,) if v.size > 1 else ():
            ET.SubElement(el, "Dimension", start=str(size))
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in spec.variables() if v.causality == "output"]
    for v in outs:
        deps = " ".join(vr[d] for d, _ in _depends(spec, v))
        ET.SubElement(ms, "Output", valueReference=vr[v.name], dependencies=deps)
    for v in outs:
        ET.SubElement(ms, "InitialUnknown", valueReference=vr[v.name])     # at init: every known
    return serialize(root)


def model_description(spec: ExportSpec) -> str:
    return model_description_fmi2(spec) if spec.fmi_major == 2 else model_description_fmi3(spec)


def build_description(spec: ExportSpec) -> str:
    """FMI 3.0 ``sources/buildDescription.xml``."""
    return build_description_xml(spec.name, c_files(spec), ("include",), ("m",))
