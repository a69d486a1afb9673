"""Writing the SSP: the SSD variants and .ssv sets generated from the FMUs' variable tables, and the .ssp archive."""
from __future__ import annotations

import io
import shutil
import zipfile
from pathlib import Path

from lxml import etree

from usmforce import paths
from usmforce.files import atomic_write_bytes
from usmforce.runtime.interface import BASE_UNITS, INPUT, INTEGER, OUTPUT, PARAMETER
from usmforce.ssp import CONNECTIONS, NS, STEP, STOP, qname as _q, variant_file

def _tables():
    from usmforce.controllers import LAWS
    import importlib
    from usmforce.plant import reference, stage
    laws = {name: importlib.import_module(cls.__module__).VARIABLES for name, cls in LAWS.items()}
    return stage.VARIABLES, reference.VARIABLES, laws


def _design_table(variant: str):
    import importlib
    from usmforce.controllers import LAWS
    return getattr(importlib.import_module(LAWS[variant].__module__), "DESIGN_PARAMETERS", None)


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


def _omsimulator_annotation(system, step: float) -> None:
    """OMSimulator's system settings: its fixed-step master ("oms-ma") at the SSD's step.

    OMSimulator (3.0) adds a system only when it finds its `org.openmodelica` annotation in the
    system: without it the C++ program fails (`[NewSystem] internal error`, then aborts). It reads
    the first ssc:Annotation of the system and matches the element names with their prefixes
    (`ssc:`, `oms:`) literally, so the annotation is the system's only one, written with those
    prefixes. The C++ program takes the step from here; its Python interface uses its own default
    (1 ms, = STEP) or `setFixedStepSize`. Both take the stop time from the DefaultExperiment, the
    C++ program only when told (`--stopTime`; it defaults to 1 s whatever the SSD says).
    """
    ann = etree.SubElement(etree.SubElement(system, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                           type="org.openmodelica")
    info = etree.SubElement(etree.SubElement(ann, _q("oms", "Annotations"), nsmap={"oms": NS["oms"]}),
                            _q("oms", "SimulationInformation"))
    etree.SubElement(info, _q("oms", "FixedStepMaster"), description="oms-ma", stepSize=repr(step),
                     absoluteTolerance="0.0001", relativeTolerance="0.0001")


def ssd_tree(variant: str, law_table, plant_table, ref_table, step: float = STEP):
    """The SSD of one variant; `step`: the fixed step both masters' annotations give (default STEP)."""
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
    _omsimulator_annotation(system, step)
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
    etree.SubElement(algo, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(step), numWorkerThreads="0")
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


def write_sources(dest: Path | None = None) -> list[Path]:
    """Write every SSD variant and .ssv set into dest (default ./ssp; deterministic: same tables, same bytes)."""
    dest = paths.ssp_dir() if dest is None else Path(dest)
    from usmforce.plant import stage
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
    # the plant and the nominal model of the earlier rounds, to compare side by side (docs/plant.md)
    path = dest / "resources" / "plant_ideal_chain.ssv"
    _write(ssv_tree("plant_ideal_chain", plant, stage.IDEAL_CHAIN), path)
    out.append(path)
    # the sourced plant with its noise calibrated on one cell of the paper (docs/calibration.md)
    path = dest / "resources" / "plant_calibrated.ssv"
    _write(ssv_tree("plant_calibrated", plant, stage.CALIBRATED), path)
    out.append(path)
    from usmforce.controllers.common import EXACT_NOMINAL
    path = dest / "resources" / "nominal_exact.ssv"
    _write(ssv_tree("nominal_exact", next(iter(laws.values())), EXACT_NOMINAL), path)
    out.append(path)
    for layers in (1, 2, 3):
        env = stage.membrane(layers)
        # the tool rests in contact at the preload on this membrane, eq. (7)
        env["x0"] = stage.static_position(stage.PRELOAD, env["k_e"], env["n"])
        path = dest / "resources" / f"membrane_{layers}layer.ssv"
        _write(ssv_tree(f"membrane_{layers}layer", plant, env), path)
        out.append(path)
    return out


def build_archive(fmu_dir: Path, dest: Path | None = None) -> Path:
    """Copy the FMUs next to the SSDs and zip the whole folder into dest/usmforce.ssp (default ./ssp)."""
    dest = paths.ssp_dir() if dest is None else Path(dest)
    write_sources(dest)
    res = dest / "resources"
    for stale in res.glob("*.fmu"):  # copies of an earlier build (a controller removed since)
        stale.unlink()
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")):
        shutil.copy2(fmu, res / fmu.name)
    archive = dest / paths.ARCHIVE
    entries = [(f, f.name) for f in sorted(dest.glob("*.ssd"))]
    entries += [(f, f"resources/{f.name}") for f in sorted(res.iterdir()) if f.suffix in (".fmu", ".ssv")]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for f, name in entries:  # fixed timestamps and modes: the same files give the same archive
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, f.read_bytes())
    return atomic_write_bytes(archive, buf.getvalue())


