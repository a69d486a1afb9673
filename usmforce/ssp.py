"""The SSP system: generated from the FMUs' variable tables, read back for the master.

Layout written by `usmforce build` (SSP 1.0):

    ssp/SystemStructure.ssd      default variant: BCITSMC
    ssp/<LAW>.ssd                one variant per other registered controller
    ssp/resources/*.ssv          parameter sets: plant_nominal, membrane_<n>layer, <LAW>_gains
                                 (the tables' values: tuned gains), <LAW>_design (pre-tuning)
    ssp/resources/*.fmu          copies of fmus/*.fmu (not committed)
    ssp/usmforce.ssp             the archive of all of the above

Each SSD wires reference -> controller -> plant: reference.f_ref -> controller.f_ref,
plant.x -> controller.x, plant.f -> controller.f, controller.u -> plant.u. Every FMU input and
output is a connector with its ssc:Real unit; the noise-free plant outputs are connectors too
(unconnected), so that a master records them. Each component has one parameter binding (libcosim
applies only the first binding of a component): the plant binds plant_nominal.ssv (every plant
parameter, one membrane layer), the controller its <LAW>_gains.ssv; the membrane_<n>layer.ssv
sets are overlays for scenarios (`parameter_sets`). A libcosim fixed-step annotation
(1 ms) sits in the default experiment; other tools ignore it.
"""
from __future__ import annotations

import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from .interface import BASE_UNITS, INPUT, INTEGER, OUTPUT, PARAMETER

ROOT = Path(__file__).resolve().parent.parent
SSP_DIR = ROOT / "ssp"
ARCHIVE = "usmforce.ssp"
DEFAULT_VARIANT = "BCITSMC"
STEP = 1e-3  # s, the paper's sampling time (dSPACE DS1104, section V)
STOP = 10.0  # s, default experiment

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
CONNECTIONS = (
    ("reference", "f_ref", "controller", "f_ref"),
    ("plant", "x", "controller", "x"),
    ("plant", "f", "controller", "f"),
    ("controller", "u", "plant", "u"),
)


class SspError(ValueError):
    """An SSD/SSV/SSP file is invalid or inconsistent; the message names the file and the element."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


# -- writing --------------------------------------------------------------------------------------
def _tables():
    from controller_fmu import LAWS
    import importlib
    from plant_fmu import reference, stage
    laws = {name: importlib.import_module(cls.__module__).VARIABLES for name, cls in LAWS.items()}
    return stage.VARIABLES, reference.VARIABLES, laws


def _design_table(variant: str):
    import importlib
    from controller_fmu import LAWS
    return getattr(importlib.import_module(LAWS[variant].__module__), "DESIGN_PARAMETERS", None)


def variant_file(variant: str) -> str:
    return "SystemStructure.ssd" if variant == DEFAULT_VARIANT else f"{variant}.ssd"


def _connectors(parent, table):
    conns = etree.SubElement(parent, _q("ssd", "Connectors"))
    for v in table:
        if v.causality in (INPUT, OUTPUT):
            c = etree.SubElement(conns, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            etree.SubElement(c, _q("ssc", "Real"), unit=v.unit)


def _binding(parent, *sources):
    pbs = etree.SubElement(parent, _q("ssd", "ParameterBindings"))
    for src in sources:
        etree.SubElement(pbs, _q("ssd", "ParameterBinding"), source=f"resources/{src}")


def ssd_tree(variant: str, law_table, plant_table, ref_table):
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap={k: NS[k] for k in ("ssd", "ssc")},
                         version="1.0", name=f"usmforce_{variant}")
    system = etree.SubElement(root, _q("ssd", "System"), name="usmforce",
                              description=f"Force-tracking impedance control, controller {variant}")
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    for name, fmu, table, bindings in (
            ("reference", "ForceReference", ref_table, ()),
            ("controller", variant, law_table, (f"{variant}_gains.ssv",)),
            ("plant", "USMPlant", plant_table, ("plant_nominal.ssv",))):
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=name,
                                type="application/x-fmu-sharedlibrary", source=f"resources/{fmu}.fmu")
        _connectors(comp, table)
        if bindings:
            _binding(comp, *bindings)
    conns = etree.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in CONNECTIONS:
        etree.SubElement(conns, _q("ssd", "Connection"), startElement=a, startConnector=ac,
                         endElement=b, endConnector=bc)
    units = etree.SubElement(root, _q("ssd", "Units"))
    used = sorted({v.unit for t in (law_table, plant_table, ref_table) for v in t if v.causality != PARAMETER})
    for u in used:
        ue = etree.SubElement(units, _q("ssc", "Unit"), name=u)
        etree.SubElement(ue, _q("ssc", "BaseUnit"), {k: str(e) for k, e in BASE_UNITS[u].items()})
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(STOP))
    # libcosim's fixed-step algorithm (its ssp_parser reads it from the default experiment). The
    # osp namespace is declared on the Annotation: libcosim (boost property_tree) takes every
    # attribute of osp:Algorithm, xmlns:osp too, for an algorithm element ("Unknown algorithm").
    ann = etree.SubElement(etree.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                           type="com.opensimulationplatform", nsmap={"osp": NS["osp"]})
    algo = etree.SubElement(ann, _q("osp", "Algorithm"))
    # numWorkerThreads 0: libcosim steps the FMUs in its own thread. pythonfmu FMUs share one
    # interpreter (no gain from threads), and libcosim 0.11 aborts the process (std::terminate)
    # when an FMU fails in a worker thread during initialisation, e.g. on an invalid parameter.
    etree.SubElement(algo, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(STEP), numWorkerThreads="0")
    return root


def ssv_tree(name: str, table, only=None):
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssv", "ssc")},
                         version="1.0", name=name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for v in table:
        if v.causality != PARAMETER or (only is not None and v.name not in only):
            continue
        value = only[v.name] if only is not None else v.start
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=v.name)
        if v.type == INTEGER:
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(value)))
        else:
            etree.SubElement(p, _q("ssv", "Real"), value=repr(float(value)), unit=v.unit)
    return root


def _write(tree, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(etree.tostring(tree, pretty_print=True, xml_declaration=True, encoding="UTF-8"))


def write_sources(dest: Path = SSP_DIR) -> list[Path]:
    """Write every SSD variant and .ssv set (deterministic: same tables, same bytes)."""
    from plant_fmu import stage
    plant, ref, laws = _tables()
    out = []
    for variant, table in laws.items():
        path = dest / variant_file(variant)
        _write(ssd_tree(variant, table, plant, ref), path)
        out.append(path)
        path = dest / "resources" / f"{variant}_gains.ssv"
        _write(ssv_tree(f"{variant}_gains", table), path)
        out.append(path)
        design = _design_table(variant)
        if design is not None:  # the pre-tuning design values, a scenario overlay (docs/tuning.md)
            path = dest / "resources" / f"{variant}_design.ssv"
            _write(ssv_tree(f"{variant}_design", design), path)
            out.append(path)
    _write(ssv_tree("plant_nominal", plant), dest / "resources" / "plant_nominal.ssv")
    out.append(dest / "resources" / "plant_nominal.ssv")
    for layers in (1, 2, 3):
        env = stage.membrane(layers)
        # the tool rests in contact at the preload on this membrane, eq. (7)
        env["x0"] = stage.static_position(stage.PRELOAD, env["k_e"], env["n"])
        path = dest / "resources" / f"membrane_{layers}layer.ssv"
        _write(ssv_tree(f"membrane_{layers}layer", plant, env), path)
        out.append(path)
    return out


def build_archive(fmu_dir: Path, dest: Path = SSP_DIR) -> Path:
    """Copy the FMUs next to the SSDs and zip the whole folder into dest/usmforce.ssp."""
    write_sources(dest)
    res = dest / "resources"
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")):
        shutil.copy2(fmu, res / fmu.name)
    archive = dest / ARCHIVE
    tmp = archive.with_suffix(".ssp.tmp")
    entries = [(f, f.name) for f in sorted(dest.glob("*.ssd"))]
    entries += [(f, f"resources/{f.name}") for f in sorted(res.iterdir()) if f.suffix in (".fmu", ".ssv")]
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for f, name in entries:  # fixed timestamps and modes: the same files give the same archive
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, f.read_bytes())
    tmp.replace(archive)
    return archive


# -- reading --------------------------------------------------------------------------------------
@dataclass
class Component:
    name: str
    source: Path
    parameters: dict = field(default_factory=dict)   # name -> value, from the bindings, in order
    connectors: dict = field(default_factory=dict)   # name -> (kind, unit)
    origins: dict = field(default_factory=dict)      # parameter name -> the file that set it


@dataclass
class SystemDescription:
    path: Path                 # the .ssd file
    name: str
    components: dict           # name -> Component, in SSD order
    connections: list          # (start element, start connector, end element, end connector)
    start: float = 0.0
    stop: float = STOP
    step: float = STEP


def _validate(root, path: Path, schema: str) -> None:
    from fmpy.ssp.ssd import validate_tree
    try:
        validate_tree(root, schema)
    except Exception as exc:
        raise SspError(f"{path}: fails the SSP 1.0 schema: {str(exc).split(':', 1)[-1].strip()}") from None


def _parse(path: Path):
    try:
        return etree.parse(str(path)).getroot()
    except OSError:
        raise SspError(f"{path}: no such file") from None
    except etree.XMLSyntaxError as exc:
        raise SspError(f"{path}: not well-formed XML: {exc}") from None


def read_ssv(path: Path) -> dict:
    root = _parse(path)
    _validate(root, path, "SystemStructureParameterValues.xsd")
    return _parameters(root, path)


def _parameters(set_element, path) -> dict:
    out = {}
    for p in set_element.findall("ssv:Parameters/ssv:Parameter", NS):
        for kind in ("Real", "Integer"):
            e = p.find(f"ssv:{kind}", NS)
            if e is not None:
                out[p.get("name")] = float(e.get("value")) if kind == "Real" else int(e.get("value"))
                break
        else:
            raise SspError(f"{path}: parameter {p.get('name')!r} is not Real or Integer (not supported)")
    return out


def read_ssd(path: Path) -> SystemDescription:
    """Read and check one SSD (schema, components' sources, connections, bindings)."""
    path = Path(path)
    root = _parse(path)
    _validate(root, path, "SystemStructureDescription.xsd")
    base = path.parent
    system = root.find("ssd:System", NS)
    comps = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        name, src = c.get("name"), c.get("source")
        source = (base / src).resolve()
        if not source.is_file():
            raise SspError(f"{path}: component {name!r} references {src!r}, which does not exist ({source})")
        comp = Component(name, source)
        for conn in c.findall("ssd:Connectors/ssd:Connector", NS):
            real = conn.find("ssc:Real", NS)
            comp.connectors[conn.get("name")] = (conn.get("kind"), None if real is None else real.get("unit"))
        for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if b.get("source"):
                values = read_ssv(base / b.get("source"))
                comp.parameters.update(values)
                comp.origins.update(dict.fromkeys(values, base / b.get("source")))
            for inline in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                values = _parameters(inline, path)
                comp.parameters.update(values)
                comp.origins.update(dict.fromkeys(values, path))
        comps[name] = comp
    connections = []
    for e in system.findall("ssd:Connections/ssd:Connection", NS):
        c = (e.get("startElement"), e.get("startConnector"), e.get("endElement"), e.get("endConnector"))
        for elem, conn, kind in ((c[0], c[1], "output"), (c[2], c[3], "input")):
            if elem not in comps:
                raise SspError(f"{path}: connection {c[0]}.{c[1]} -> {c[2]}.{c[3]} names the missing component {elem!r}")
            if conn not in comps[elem].connectors:
                raise SspError(f"{path}: connection {c[0]}.{c[1]} -> {c[2]}.{c[3]}: component {elem!r} has no connector {conn!r}")
            if comps[elem].connectors[conn][0] != kind:
                raise SspError(f"{path}: connection {c[0]}.{c[1]} -> {c[2]}.{c[3]}: {elem}.{conn} is not an {kind}")
        connections.append(c)
    desc = SystemDescription(path, system.get("name"), comps, connections)
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        desc.start = float(de.get("startTime", 0.0))
        desc.stop = float(de.get("stopTime", STOP))
    return desc


class SspFolder:
    """An SSP as a folder: an SSD folder as is, or an .ssp archive extracted to a temporary folder."""

    def __init__(self, path: Path):
        from .fmu import FmuError, safe_extract
        path = Path(path)
        self._tmp = None
        if path.is_dir():
            self.root = path
        elif path.is_file():
            self._tmp = Path(tempfile.mkdtemp(prefix="usmforce_ssp_"))
            try:
                safe_extract(path, self._tmp)
            except FmuError as exc:
                self.close()
                raise SspError(str(exc)) from None
            self.root = self._tmp
        else:
            raise SspError(f"{path}: no such SSD folder or .ssp archive")

    def variants(self) -> dict:
        """Controller variant name -> SSD file (a variant is named after its controller FMU)."""
        out = {}
        for ssd in sorted(self.root.glob("*.ssd")):
            root = _parse(ssd)
            for c in root.iterfind(".//ssd:Component", NS):
                if c.get("name") == "controller":
                    out[Path(c.get("source")).stem] = ssd
        return out

    def ssd(self, variant: str | None = None) -> SystemDescription:
        if variant is None:
            return read_ssd(self.root / "SystemStructure.ssd")
        found = self.variants()
        if variant not in found:
            raise SspError(f"{self.root}: unknown controller variant {variant!r}; available: {', '.join(sorted(found))}")
        return read_ssd(found[variant])

    def close(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
