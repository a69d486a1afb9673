"""Reading the SSP back for the master: SSD and .ssv parsing (schema-checked), SSP folders and archives."""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from usmforce.files import not_regular
from usmforce.ssp import NS, STEP, STOP, SspError, find_roles, has_role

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

    def roles(self, explicit: dict | None = None) -> dict:
        """role (plant, controller, reference) -> component name, by interface (usmforce.ssp.find_roles)."""
        return find_roles({n: {c: kind for c, (kind, _) in comp.connectors.items()}
                           for n, comp in self.components.items()}, self.path, explicit)


_READ: dict = {}   # (what, path, size, mtime) -> parsed root or values: a file version is read and checked once


def _version(path: Path):
    """(resolved path, size, mtime) of a regular file, the key of what was read from it; None if it cannot be
    stat'ed (then it is read each time, and the reader says what is wrong)."""
    try:
        st = Path(path).stat()
        return str(Path(path).resolve()), st.st_size, st.st_mtime_ns
    except OSError:
        return None


def _once(what: str, path: Path, read):
    """read() of `path`, kept per file version (a worker, a sweep and its check read the same SSDs and .ssv
    sets again and again); the caller treats the result as read-only."""
    version = _version(path)
    if version is None:
        return read()
    key = (what, *version)
    if key not in _READ:
        if len(_READ) > 256:
            _READ.clear()
        _READ[key] = read()
    return _READ[key]


def _validate(root, path: Path, schema: str) -> None:
    from fmpy.ssp.ssd import validate_tree
    try:
        validate_tree(root, schema)
    except Exception as exc:
        raise SspError(f"{path}: fails the SSP 1.0 schema: {str(exc).split(':', 1)[-1].strip()}") from None


def _parse(path: Path):
    why = not_regular(path)
    if why is not None:
        raise SspError(f"{path}: {why}")

    def parse():
        try:
            return etree.parse(str(path)).getroot()
        except OSError as exc:
            raise SspError(f"{path}: cannot be read ({exc})") from None
        except etree.XMLSyntaxError as exc:
            raise SspError(f"{path}: not well-formed XML: {exc}") from None
    return _once("xml", path, parse)


def _checked(path: Path, schema: str):
    """The parsed root of `path`, checked against the SSP 1.0 `schema` (once per file version)."""
    def check():
        root = _parse(path)
        _validate(root, path, schema)
        return root
    return _once(schema, path, check)


def read_ssv(path: Path) -> dict:
    return dict(_once("ssv", path, lambda: _parameters(_checked(path, "SystemStructureParameterValues.xsd"), path)))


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
    root = _checked(path, "SystemStructureDescription.xsd")
    base = path.parent
    system = root.find("ssd:System", NS)
    comps = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        name, src = c.get("name"), c.get("source")
        source = (base / src).resolve()
        why = not_regular(source)
        if why == "no such file":
            raise SspError(f"{path}: component {name!r} references {src!r}, which does not exist ({source})"
                           + build_hint(source))
        if why is not None:
            raise SspError(f"{path}: component {name!r} references {src!r} ({source}): {why}")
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


def build_hint(path: Path) -> str:
    """What to do about a missing system or FMU that `usmforce build` makes (./ssp, ./ssp/native, ./fmus)."""
    from usmforce import paths
    made = {paths.ssp_dir(), paths.ssp_dir() / "native", paths.fmu_dir(), paths.fmu_dir() / "native"}
    inside = [d for d in made if Path(path).resolve() == d.resolve() or d.resolve() in Path(path).resolve().parents]
    if not inside:
        return ""
    native = any(d.name == "native" for d in inside)
    return ("; run `usmforce build` first (it writes ./fmus and ./ssp" + (", and ./ssp/native with a C compiler"
            if native else "") + "), or rebuild if you removed it")


class SspFolder:
    """An SSP as a folder: an SSD folder as is, or an .ssp archive extracted to a temporary folder."""

    def __init__(self, path: Path):
        from usmforce.fmi.fmu import FmuError, safe_extract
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
            except BaseException:     # disk full (an OSError naming the temporary folder), Ctrl-C: nothing left
                self.close()
                raise
            self.root = self._tmp
        elif not_regular(path) != "no such file":
            raise SspError(f"{path}: {not_regular(path)}; need an SSD folder or an .ssp archive")
        else:
            raise SspError(f"{path}: no such SSD folder or .ssp archive" + build_hint(path))

    def variants(self) -> dict:
        """Controller variant name -> SSD file: a variant is named after the FMU file of the component
        with the controller interface (inputs x, f, f_ref; output u), whatever the component is called."""
        def find(ssd):
            out = {}
            for c in _parse(ssd).iterfind(".//ssd:Component", NS):
                conns = {e.get("name"): e.get("kind") for e in c.iterfind("ssd:Connectors/ssd:Connector", NS)}
                if has_role(conns, "controller"):
                    out[Path(c.get("source")).stem] = ssd
            return out
        out = {}
        for ssd in sorted(self.root.glob("*.ssd")):
            out.update(_once("variants", ssd, lambda ssd=ssd: find(ssd)))   # once per SSD file version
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
