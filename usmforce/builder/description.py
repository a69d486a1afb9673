"""The native FMUs' modelDescription.xml, FMI 2.0 and FMI 3.0, written from the variable tables directly.

One reading of a model's interface (`interface`: every variable's FMI attributes, the units, the model
structure) from its variable table (`usmforce.plant.stage.VARIABLES`, each law module's `VARIABLES`, ...)
and its slave's declarations (description, author, licence, FEEDTHROUGH, INITIAL_FROM_PARAMETERS of
fmu_runtime/slave.py's TableSlave and its subclasses, read from their source, `slave_declarations`: the
build imports neither the slaves nor pythonfmu), then one writer per FMI version (`fmi2`, `fmi3`), each
named by its usmforce.builder.versions record. The FMI 2.0 text is the one the pythonfmu slave class writes
(`TableSlave.to_xml` over pythonfmu's writer: the same attributes in the same order, start values as
`%.16g` unless that does not round-trip, then `repr`), with the native capabilities and <SourceFiles>;
the FMI 3.0 text is the same interface in FMI 3.0's form. tests/native/test_fmi3.py compares the two
descriptions of every model, and the reproducible-build tests the whole FMUs.
"""
from __future__ import annotations

import ast
import importlib
from dataclasses import dataclass
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, tostring

from usmforce import paths
from usmforce.runtime.interface import BASE_UNITS, INPUT, INTEGER, OUTPUT, PARAMETER

GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"
#: the generationTool of every native FMU. It names the builder's module as it was called when the
#: FMUs were first released (now usmforce.builder.native): kept so that the FMUs stay byte for byte the same.
GENERATION_TOOL = "usmforce {version} (usmforce.tools.native_build, C99)"
#: the independent variable of the FMI 3.0 FMUs; its value reference is the first after the table's
FMI3_TIME = "time"
#: pythonfmu's (and so the FMI 2.0 FMUs') log categories, in its order
FMI2_LOG_CATEGORIES = (
    ("logStatusWarning", "Log messages with fmi2Warning status."),
    ("logStatusDiscard", "Log messages with fmi2Discard status."),
    ("logStatusError", "Log messages with fmi2Error status."),
    ("logStatusFatal", "Log messages with fmi2Fatal status."),
    ("logAll", "Log all messages."),
)


# ---- the slaves' declarations, from their source ------------------------------------------------
@dataclass(frozen=True)
class SlaveDeclaration:
    """What a model's slave class declares beyond its variable table (fmu_runtime/slave.py)."""
    description: str
    author: str
    license: str
    feedthrough: bool               # the outputs depend directly on the inputs (FMI 2.0 dependencies)
    initial_from_parameters: bool   # the outputs after initialisation are computed from the parameters


def _class_literals(path: Path) -> dict:
    """{class name: (base names, {attribute: literal value})} of the classes of a module's source."""
    out = {}
    for node in ast.parse(path.read_text(), str(path)).body:
        if not isinstance(node, ast.ClassDef):
            continue
        attrs = {}
        for stmt in node.body:
            targets = stmt.targets if isinstance(stmt, ast.Assign) else \
                [stmt.target] if isinstance(stmt, ast.AnnAssign) and stmt.value is not None else []
            for target in targets:
                if isinstance(target, ast.Name):
                    try:
                        attrs[target.id] = ast.literal_eval(stmt.value)
                    except ValueError:
                        pass   # not a literal: not a declaration this reader needs
        out[node.name] = ([b.id for b in node.bases if isinstance(b, ast.Name)], attrs)
    return out


def slave_declarations(package: str, cls: str, description: str | None = None) -> SlaveDeclaration:
    """The declarations of the slave class `cls` of the FMU-side package `package` ("plant",
    "controllers"), its base classes' where it has none (read from slaves.py and the runtime's
    slave.py); `description` if given (the controllers' classes are made from their law module:
    controller_fmu/slaves.py, the first line of the module's docstring), else the class's DESCRIPTION."""
    classes = {**_class_literals(paths.fmu_package_dir("runtime") / "slave.py"),
               **_class_literals(paths.fmu_package_dir(package) / "slaves.py")}

    def look(name: str, attr: str):
        bases, attrs = classes[name]
        if attr in attrs:
            return attrs[attr]
        for base in bases:
            if base in classes:
                found = look(base, attr)
                if found is not None:
                    return found
        return None
    return SlaveDeclaration(description if description is not None else look(cls, "DESCRIPTION"),
                            look(cls, "author"), look(cls, "license"), bool(look(cls, "FEEDTHROUGH")),
                            bool(look(cls, "INITIAL_FROM_PARAMETERS")))


def law_description(name: str, module: str) -> str:
    """A controller slave's description: the first line of its law module's docstring (controller_fmu/slaves.py)."""
    return ((importlib.import_module(module).__doc__ or name).strip().splitlines()[0])


# ---- the interface, once ------------------------------------------------------------------------
@dataclass(frozen=True)
class Variable:
    """One variable of the table as FMI sees it (value reference = its index in the table)."""
    name: str
    vr: int
    description: str | None
    causality: str        # "parameter", "input", "output"
    variability: str      # "fixed", "continuous"
    initial: str | None   # "calculated" for outputs
    integer: bool
    start: str | None     # the start value's text; None for the outputs (initial="calculated")
    unit: str | None      # Real variables with a unit only


@dataclass(frozen=True)
class Interface:
    model: str
    declaration: SlaveDeclaration
    variables: tuple       # of Variable
    units: tuple           # the units in order of first use, each with its BASE_UNITS exponents (or none)
    outputs: tuple         # value references of the outputs
    inputs: tuple          # value references of the inputs
    parameters: tuple      # value references of the parameters


def _start(var) -> str:
    if var.type == INTEGER:
        return str(int(var.start))
    start = float(var.start)
    text = f"{start:.16g}"   # pythonfmu's format, which does not round-trip every double: then repr
    return text if float(text) == start else repr(start)


def interface(model: str, variables, declaration: SlaveDeclaration) -> Interface:
    """The FMI interface of a model from its variable table and its slave's declarations."""
    kinds = {PARAMETER: ("parameter", "fixed", None), INPUT: ("input", "continuous", None),
             OUTPUT: ("output", "continuous", "calculated")}
    out, units = [], []
    for i, v in enumerate(variables):
        causality, variability, initial = kinds[v.causality]
        integer = v.type == INTEGER
        unit = v.unit if not integer and v.unit else None
        if unit and unit not in units:
            units.append(unit)
        out.append(Variable(v.name, i, v.description, causality, variability, initial, integer,
                            None if v.causality == OUTPUT else _start(v), unit))
    by = {c: tuple(x.vr for x in out if x.causality == c) for c in ("output", "input", "parameter")}
    return Interface(model, declaration, tuple(out), tuple(units), by["output"], by["input"], by["parameter"])


def _unit_definitions(parent: Element, units) -> None:
    if units:
        ud = SubElement(parent, "UnitDefinitions")
        for u in units:
            ue = SubElement(ud, "Unit", name=u)
            if u in BASE_UNITS:
                SubElement(ue, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[u].items()})


def _attributes(v: Variable) -> dict:
    """A variable's attributes that both versions write, in their order (none where it has no value)."""
    out = {"name": v.name, "valueReference": str(v.vr)}
    if v.description is not None:
        out["description"] = v.description
    out.update({"causality": v.causality, "variability": v.variability})
    if v.initial:
        out["initial"] = v.initial
    return out


def _text(root: Element) -> bytes:
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


def _output_dependencies(it: Interface) -> str:
    """FMI 2.0's dependencies of every output: the inputs' 1-based indices (feedthrough), else none."""
    return " ".join(str(vr + 1) for vr in it.inputs) if it.declaration.feedthrough else ""


def _initial_dependencies(it: Interface) -> tuple:
    """The value references every output depends on at initialisation: every parameter (a core is built
    from all of them), or none (the output keeps its start value until the first step)."""
    return it.parameters if it.declaration.initial_from_parameters else ()


# ---- FMI 2.0 ------------------------------------------------------------------------------------
def fmi2(it: Interface, sources: list[str], stamp: str, guid: str = GUID_PLACEHOLDER) -> bytes:
    """FMI 2.0's modelDescription: native capabilities (no execution tool, FMU state get/set/serialise),
    <SourceFiles> of the .c files of `sources`, units, log categories, the outputs' dependencies and
    InitialUnknowns (see TableSlave.to_xml for why each is as it is)."""
    from usmforce.version import __version__
    d = it.declaration
    attrs = {"fmiVersion": "2.0", "modelName": it.model, "guid": guid,
             "generationTool": GENERATION_TOOL.format(version=__version__), "generationDateAndTime": stamp,
             "variableNamingConvention": "structured"}
    for key, value in (("description", d.description), ("author", d.author), ("license", d.license)):
        if value is not None:
            attrs[key] = value
    attrs["version"] = __version__
    root = Element("fmiModelDescription", attrs)
    cs = SubElement(root, "CoSimulation", {
        "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "modelIdentifier": it.model,
        "canNotUseMemoryManagementFunctions": "true"})
    files = SubElement(cs, "SourceFiles")
    for name in sources:
        if name.endswith(".c"):
            SubElement(files, "File", {"name": name})
    _unit_definitions(root, it.units)
    cats = SubElement(root, "LogCategories")
    for name, text in FMI2_LOG_CATEGORIES:
        SubElement(cats, "Category", {"name": name, "description": text})
    variables = SubElement(root, "ModelVariables")
    for v in it.variables:   # the typed element: start, then unit
        typed = {key: value for key, value in (("start", v.start), ("unit", v.unit)) if value}
        SubElement(SubElement(variables, "ScalarVariable", _attributes(v)), "Integer" if v.integer else "Real", typed)
    structure = SubElement(root, "ModelStructure")
    if it.outputs:
        deps = _output_dependencies(it)
        node = SubElement(structure, "Outputs")
        for vr in it.outputs:
            attrs = {"index": str(vr + 1), "dependencies": deps}
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in it.inputs)
            SubElement(node, "Unknown", attrs)
        init = SubElement(structure, "InitialUnknowns")
        params = " ".join(str(vr + 1) for vr in _initial_dependencies(it))
        for vr in it.outputs:
            SubElement(init, "Unknown", {"index": str(vr + 1), "dependencies": params})
    return _text(root)


# ---- FMI 3.0 ------------------------------------------------------------------------------------
def fmi3(it: Interface, sources: list[str], stamp: str, guid: str = GUID_PLACEHOLDER) -> bytes:
    """FMI 3.0's modelDescription of the same interface: Float64 (Real) and Int32 (Integer) variables, the
    independent variable `time` at value reference len(table), <ModelStructure> of <Output> and
    <InitialUnknown> by value reference, the co-simulation capabilities (FMU state get/set/serialise, no
    event mode), instantiationToken = the GUID. `sources` are listed by buildDescription.xml
    (build_description), not here."""
    from usmforce.version import __version__
    d = it.declaration
    attrs = {"fmiVersion": "3.0", "modelName": it.model}
    for key, value in (("description", d.description), ("author", d.author)):
        if value is not None:
            attrs[key] = value
    attrs["version"] = __version__
    if d.license is not None:
        attrs["license"] = d.license
    attrs.update({"generationTool": GENERATION_TOOL.format(version=__version__), "generationDateAndTime": stamp,
                  "variableNamingConvention": "structured", "instantiationToken": guid})
    root = Element("fmiModelDescription", attrs)
    SubElement(root, "CoSimulation", {
        "modelIdentifier": it.model, "needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "canHandleVariableCommunicationStepSize": "true", "hasEventMode": "false"})
    _unit_definitions(root, it.units)
    cats = SubElement(root, "LogCategories")
    SubElement(cats, "Category", {"name": "logStatusError", "description": "Log messages with fmi3Error status."})
    variables = SubElement(root, "ModelVariables")
    SubElement(variables, "Float64", {"name": FMI3_TIME, "valueReference": str(len(it.variables)),
                                      "causality": "independent", "variability": "continuous",
                                      "description": "simulation time"})
    for v in it.variables:   # one element: unit, then start
        out = _attributes(v)
        out.update({key: value for key, value in (("unit", v.unit), ("start", v.start)) if value})
        SubElement(variables, "Int32" if v.integer else "Float64", out)
    structure = SubElement(root, "ModelStructure")
    for vr in it.outputs:
        # An output that depends on inputs (the controller's u on x, f, f_ref) gets no list: FMI 3.0 then
        # reads "depends on every known" (2.4.8), true for u. The list by value reference ("0 1 2") is
        # correct FMI 3.0, but OMSimulator 3.0 reads an FMI 3.0 <Output>'s dependencies as FMI 2.0 1-based
        # indices into the variable list (its defect): value reference 0 fails ("bad dependency on
        # variable with index 0", "erroneous dependencies detected", the FMU is not added) and the others
        # name the wrong variables. Without the attribute both readings agree. The outputs without
        # dependencies keep their empty list, read alike by both.
        SubElement(structure, "Output", {"valueReference": str(vr)} if _output_dependencies(it)
                   else {"valueReference": str(vr), "dependencies": ""})
    for vr in it.outputs:
        # <InitialUnknown>: by value reference (the parameters', or none). OMSimulator 3.0 does not read
        # them (its reader looks for FMI 2.0's <InitialUnknowns>) and takes every output to depend on every
        # input at start-up: its "Alg. loop" message for the FMI 3.0 system
        SubElement(structure, "InitialUnknown", {"valueReference": str(vr),
                                                 "dependencies": " ".join(str(p) for p in _initial_dependencies(it))})
    return _text(root)


def build_description(model: str, sources: list[str]) -> bytes:
    """sources/buildDescription.xml of an FMI 3.0 FMU: every .c file of sources/ in one C99 source file
    set, linked with libm (the flags the binaries are built with: docs/native.md)."""
    root = Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = SubElement(root, "BuildConfiguration", {"modelIdentifier": model})
    files = SubElement(config, "SourceFileSet", {"language": "C99", "compilerOptions": "-ffp-contract=off"})
    for name in sources:
        if name.endswith(".c"):
            SubElement(files, "SourceFile", {"name": name})
    SubElement(config, "Library", {"name": "m", "external": "true",
                                   "description": "the C math library (libm; a part of the C runtime on Windows)"})
    return _text(root)
