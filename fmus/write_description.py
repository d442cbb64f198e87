"""Generate ``modelDescription.xml``, ``buildDescription.xml`` and the C ``model_config.h``.

All three come from one :class:`fmus.models.ModelSpec`, so the binary and its
description agree by construction (value references, start values, sizes and
the GUID / instantiationToken the C code checks).
"""

from __future__ import annotations

import hashlib
import uuid
import xml.etree.ElementTree as ET

from .models import UNITS, ModelSpec, Var

GENERATION_TOOL = "lbkan-fmu fmus.build_fmus"
LOG_CATEGORIES = {
    "logEvents": "informational messages (only with logging on)",
    "logStatusDiscard": "why a step was discarded (only with logging on)",
    "logStatusError": "errors (always reported)",
    "logStatusFatal": "fatal errors (always reported)",
}


def _num(value: float) -> str:
    """Shortest text that parses back to the same double (C and XML alike)."""
    return repr(float(value))


def instantiation_token(spec: ModelSpec) -> str:
    """A GUID that changes whenever the variable interface changes."""
    digest = hashlib.sha256(repr((spec.fmi_version, spec.variables())).encode()).hexdigest()
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"lbkan-fmu/{spec.name}/{digest}")) + "}"


def _c_files(spec: ModelSpec) -> list[str]:
    return [f for f in spec.sources() if f.endswith(".c")]


def _units(spec: ModelSpec, parent: ET.Element) -> None:
    used = sorted({v.unit for v in spec.variables() if v.unit})
    if not used:
        return
    defs = ET.SubElement(parent, "UnitDefinitions")
    for name in used:
        unit = ET.SubElement(defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})


def _common_tail(spec: ModelSpec, root: ET.Element) -> None:
    _units(spec, root)
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        ET.SubElement(cats, "Category", name=name, description=text)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize="0.001")


def _deps(spec: ModelSpec, state_key, input_key) -> tuple[list[str], list[str]]:
    """Dependencies of the outputs f_i and of der(x_i), as FMI 2.0 indices or FMI 3.0 vrs."""
    if spec.gain:   # tau_i = K u_i: each output feeds through from its input; no states
        return [input_key(i) for i in range(spec.n)], []
    f_deps = [" ".join(state_key(j) for j in d) for d in spec.drift_deps]
    der_deps = [" ".join([*(state_key(j) for j in states), *(input_key(i) for i in inputs)])
                for states, inputs in spec.der_deps()]
    return f_deps, der_deps


def _variable_attrs(v: Var) -> dict[str, str]:
    """The attributes every variable has (FMI 2.0 ScalarVariable, FMI 3.0 typed element)."""
    attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
             "causality": v.causality, "variability": v.variability}
    if v.initial and v.causality != "input":
        attrs["initial"] = v.initial
    return attrs


def _real_attrs(v: Var, attrs: dict[str, str], ref) -> dict[str, str]:
    """``attrs`` with a real variable's start, unit and derivative; ``ref(vr)`` names the derivative's state."""
    if v.start is not None:
        attrs["start"] = _num(v.start)
    if v.unit:
        attrs["unit"] = v.unit
    if v.derivative_of is not None:
        attrs["derivative"] = ref(v.derivative_of)
    return attrs


def model_description_fmi2(spec: ModelSpec) -> str:
    variables = spec.variables()
    index = {v.vr: k + 1 for k, v in enumerate(variables)}   # FMI 2.0 refers to 1-based positions
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=spec.name,
                      guid=instantiation_token(spec), description=spec.description,
                      generationTool=GENERATION_TOOL, variableNamingConvention="flat",
                      numberOfEventIndicators="0")
    state_caps = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
    for kind, enabled, caps in (
        ("ModelExchange", spec.model_exchange, {"completedIntegratorStepNotNeeded": "true"}),
        ("CoSimulation", spec.co_simulation, {"canHandleVariableCommunicationStepSize": "true"}),
    ):
        if enabled:
            iface = ET.SubElement(root, kind, modelIdentifier=spec.name, **caps, **state_caps)
            files = ET.SubElement(iface, "SourceFiles")
            for f in _c_files(spec):
                ET.SubElement(files, "File", name=f)
    _common_tail(spec, root)

    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        sv = ET.SubElement(mv, "ScalarVariable", _variable_attrs(v))
        if v.integer:
            ET.SubElement(sv, "Integer", start=str(v.start), min=str(v.min), max=str(v.max))
            continue
        ET.SubElement(sv, "Real", _real_attrs(v, {}, lambda vr: str(index[vr])))

    f_deps, der_deps = _deps(spec, lambda j: str(index[1 + j]), lambda i: str(index[21 + i]))
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    for v in variables:
        if v.causality == "output":
            deps = str(index[v.vr]) if v.kind == "STATE" else f_deps[v.index]
            ET.SubElement(outputs, "Unknown", index=str(index[v.vr]), dependencies=deps)
    ders = ET.SubElement(ms, "Derivatives") if any(v.kind == "DERIVATIVE" for v in variables) else None
    for v in variables:
        if v.kind == "DERIVATIVE":
            ET.SubElement(ders, "Unknown", index=str(index[v.vr]), dependencies=der_deps[v.index])
    initial = ET.SubElement(ms, "InitialUnknowns")
    for v in variables:   # must be in increasing index order
        if v.kind in ("DERIVATIVE", "OUTPUT"):
            ET.SubElement(initial, "Unknown", index=str(index[v.vr]))
    return serialize(root)


def model_description_fmi3(spec: ModelSpec) -> str:
    variables = spec.variables()
    root = ET.Element("fmiModelDescription", fmiVersion="3.0", modelName=spec.name,
                      instantiationToken=instantiation_token(spec), description=spec.description,
                      generationTool=GENERATION_TOOL, variableNamingConvention="flat")
    state_caps = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
    if spec.model_exchange:
        ET.SubElement(root, "ModelExchange", modelIdentifier=spec.name, **state_caps)
    if spec.co_simulation:
        ET.SubElement(root, "CoSimulation", modelIdentifier=spec.name, **state_caps,
                      canHandleVariableCommunicationStepSize="true")
    _common_tail(spec, root)

    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        attrs = _variable_attrs(v)
        if v.integer:
            attrs.update(start=str(v.start), min=str(v.min), max=str(v.max))
            ET.SubElement(mv, "Int32", attrs)
            continue
        ET.SubElement(mv, "Float64", _real_attrs(v, attrs, str))

    f_deps, der_deps = _deps(spec, lambda j: str(1 + j), lambda i: str(21 + i))
    ms = ET.SubElement(root, "ModelStructure")
    for v in variables:
        if v.causality == "output":
            deps = str(v.vr) if v.kind == "STATE" else f_deps[v.index]
            ET.SubElement(ms, "Output", valueReference=str(v.vr), dependencies=deps)
    for v in variables:
        if v.kind == "DERIVATIVE":
            ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr),
                          dependencies=der_deps[v.index])
    for v in variables:
        if v.kind in ("DERIVATIVE", "OUTPUT"):
            ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    return serialize(root)


def model_description(spec: ModelSpec) -> str:
    return model_description_fmi2(spec) if spec.fmi_version == "2.0" else model_description_fmi3(spec)


def build_description(spec: ModelSpec) -> str:
    """FMI 3.0 ``sources/buildDescription.xml`` (FMI 2.0 lists its files in ``<SourceFiles>``)."""
    return build_description_xml(spec.name, _c_files(spec))


def build_description_xml(model_identifier: str, c_files, include_dirs=(), libraries=()) -> str:
    """An FMI 3.0 ``buildDescription.xml``: one C99 file set (paths relative to ``sources/``)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    fs = ET.SubElement(bc, "SourceFileSet", language="C99", compilerOptions="-ffp-contract=off")
    for f in c_files:
        ET.SubElement(fs, "SourceFile", name=f)
    for d in include_dirs:
        ET.SubElement(fs, "IncludeDirectory", name=d)
    for lib in libraries:
        ET.SubElement(bc, "Library", name=lib)
    return serialize(root)


def serialize(root: ET.Element) -> str:
    """``root`` as an indented XML document with its declaration (the written descriptions' one form)."""
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _c_number(v: Var) -> str:
    return str(int(v.start)) + ".0" if v.integer else ("0.0" if v.start is None else _num(v.start))


def _c_int(value: int) -> str:
    # -2147483648 is not an int literal in C (it is -(2147483648L)).
    return "(-2147483647 - 1)" if value == -(2**31) else str(value)


def model_config_header(spec: ModelSpec) -> str:
    """``common/model_config.h``: sizes, parameter indices and the variable table for the C code."""
    lines = [
        f"/* Generated by fmus/build_fmus.py from fmus/models.py for {spec.name}: do not edit. */",
        "#ifndef LBKAN_MODEL_CONFIG_H",
        "#define LBKAN_MODEL_CONFIG_H",
        f'#define MODEL_IDENTIFIER "{spec.name}"',
        '#define COMPONENT_HEADER "model.h"',
        "#define COMPONENT_HAS_INTS 1",
        "#define COMPONENT_HAS_BOOLS 0",
        f'#define INSTANTIATION_TOKEN "{instantiation_token(spec)}"',
        f"#define MODEL_HAS_CS {int(spec.co_simulation)}",
        f"#define MODEL_HAS_ME {int(spec.model_exchange)}",
        f"#define N_STATES {spec.n}",
        f"#define N_INPUTS {len(spec.input_names)}",
        f"#define MODEL_SECOND_ORDER {int(spec.second_order)}",
        f"#define N_REAL_PARAMS {len(spec.real_params())}",
        f"#define N_INT_PARAMS {len(spec.int_params())}",
    ]
    lines += [f"#define RP_{p.name} {k}" for k, p in enumerate(spec.real_params())]
    lines += [f"#define IP_{p.name} {k}" for k, p in enumerate(spec.int_params())]
    lines.append("/* { vr, kind, index, start, min, max, name } */")
    lines.append("#define MODEL_VARIABLES \\")
    for v in spec.variables():
        lo, hi = (_c_int(v.min), _c_int(v.max)) if v.integer else ("0", "0")
        lines.append(f'    {{ {v.vr}u, VAR_{v.kind}, {v.index}, {_c_number(v)}, {lo}, {hi}, "{v.name}" }}, \\')
    lines[-1] = lines[-1].rstrip(" \\").rstrip(",")
    lines.append("#endif")
    return "\n".join(lines) + "\n"
