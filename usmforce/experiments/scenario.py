"""Scenario files (TOML): what to simulate, checked key by key.

A scenario names the system and the controller, parameter sets and overrides, the reference, the
run length and the metrics window. `base = "other.toml"` inherits another scenario (tables are
merged key by key, the file's own values win). Every problem raises `ScenarioError` naming the
file and the key. The keys, their types and defaults: KEY_DOCS below (docs/scenarios.md is written
from it by `python -m usmforce.tools.docs`).
"""
from __future__ import annotations

import copy
import difflib
import math
import os
import stat
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from usmforce.ssp import DEFAULT_VARIANT
from usmforce import paths
from usmforce.errors import ScenarioError, shown, unknown_keys, unknown_names
from usmforce.files import not_regular

COMPONENT_TABLES = ("reference", "plant", "controller")


@dataclass
class Scenario:
    name: str
    path: Path | None
    description: str = ""
    system: Path = field(default_factory=paths.ssp_dir)   # default ./ssp
    variant: str = DEFAULT_VARIANT
    controller_fmu: Path | None = None
    ports: dict = field(default_factory=dict)       # controller role variable -> the controller FMU's own name
    parameter_sets: dict = field(default_factory=dict)
    overrides: dict = field(default_factory=dict)   # component -> {name: value}
    stop_time: float = 10.0
    step_size: float = 1e-3
    mode: str = "gauss-seidel"
    command_delay: int = 0
    zero_start: bool = False
    dropout: tuple = ()
    metrics_window: tuple = (2.0, 10.0)
    settle_band: float | None = None
    record: list | None = None
    roles: dict = field(default_factory=dict)       # role -> component name (default: found by interface)


FLAVOURS = ("python", "native")   # the pythonfmu FMUs (./ssp) or the native C ones (./ssp/native), bit-identical

#: every key of a scenario file: (what it holds, its default); the one list (docs/scenarios.md is generated from it)
KEY_DOCS = {
    "name": ("string: the run's name, its folder under the results folder: one folder name (no '/' or '\\\\', not "
             "empty, not starting with '.', not ending in '.failed', at most 128 bytes; docs/errors.md)",
             "the file name without .toml"),
    "description": ("string", '""'),
    "base": ("string: path of a scenario this one inherits (tables merged key by key, this file's values win)",
             "none"),
    "system": ("string: an .ssp archive or SSD folder", "./ssp (./ssp/native with flavour native)"),
    "flavour": ('"python" or "native": the FMUs of ./ssp (pythonfmu) or ./ssp/native (C); set system or flavour, '
                'not both. The command line\'s --flavour auto (its default) takes native when built', '"python"'),
    "variant": ("string: the controller variant, named after the controller FMU's file in the system (a component "
                "with the controller interface: inputs x, f, f_ref, output u), e.g. PIDC for PIDC.fmu, whatever the "
                "SSD file or the component is called", '"BCITSMC"'),
    "controller_fmu": ("string: path of a controller FMU that replaces the variant's controller", "none"),
    "ports": ("table: the controller FMU's own names of the controller interface, e.g. { x = \"In1\", f = \"In2\", "
              "f_ref = \"In3\", u = \"Out1\" } (keys x, f, f_ref, u; the others keep their names); needs "
              "controller_fmu. Values in other units than m, N, V are converted: the units the FMU declares (mm, "
              "mN, mV, ...), or for an FMU that declares none the unit the mapping names, \"In2 [mN]\"; a mapped "
              "variable with no unit either way is refused", "{}"),
    "parameter_sets": ("table: component -> list of .ssv names (in the system's resources/) or paths, applied "
                       "after the SSD's own", "none"),
    "reference": ("table: ForceReference parameters (docs/parameters.md); shape also by name: \"scurve\", "
                  "\"step\", \"ramp\", \"constant\", ...", "the FMU's defaults"),
    "plant": ("table: USMPlant parameter overrides (docs/parameters.md)", "none"),
    "controller": ("table: controller parameter overrides (docs/parameters.md)", "none"),
    "roles": ("table: role (plant, controller, reference) -> SSD component name", "the one component with the "
              "role's interface (usmforce.ssp.ROLES)"),
    "stop_time": ("number > 0 [s]", "10.0"),
    "step_size": ("number > 0 [s] that divides stop_time: the communication step", "0.001"),
    "mode": ('"gauss-seidel" or "jacobi": the master order', '"gauss-seidel"'),
    "command_delay": ("whole number >= 0 [samples]: an extra delay of u (a FIFO in the master)", "0"),
    "zero_start": ("true/false: inputs read 0 at the first exchange", "false"),
    "dropout": ("list of times [s] on the step grid: the controller reads x = f = 0 there (a bad sample)", "[]"),
    "metrics_window": ("[t0, t1] [s], 0 <= t0 < t1 <= stop_time: the window of the error statistics",
                       "[min(2, stop_time/2), stop_time]"),
    "settle_band": ("number > 0 [N]: also report contact overshoot and settling time into this band", "none"),
    "record": ('list of "component.output": the columns recorded (those the metrics need always are)',
               "every connector output"),
}
KEYS = set(KEY_DOCS)


def system_of(flavour: str) -> Path:
    """The SSP folder of a flavour: ./ssp (pythonfmu FMUs) or ./ssp/native (native C FMUs)."""
    return paths.ssp_dir() / "native" if flavour == "native" else paths.ssp_dir()


def with_flavour(raw: dict, flavour: str | None, where: str) -> dict:
    """A scenario table with `flavour` set (None: as it is). "auto": native when ./ssp/native holds
    the plant and this run's controller (a law without a C core, e.g. a new one, stays python),
    and a table that names its own `system` or `flavour` keeps it; an explicit flavour is an error
    for a table with its own system or another flavour."""
    if flavour is None:
        return raw
    if flavour == "auto":
        if "system" in raw or "flavour" in raw:
            return raw
        native = system_of("native") / "resources"
        controller_ok = "controller_fmu" in raw or (native / f"{raw.get('variant', DEFAULT_VARIANT)}.fmu").is_file()
        flavour = "native" if paths.native_built() and controller_ok else "python"
    elif flavour not in FLAVOURS:
        raise ScenarioError(f"{where}: flavour {shown(flavour)}; use {', '.join(map(repr, FLAVOURS))} or 'auto'")
    elif "system" in raw:
        raise ScenarioError(f"{where}: names its own system ({raw['system']}); a flavour cannot replace it")
    elif raw.get("flavour", flavour) != flavour:
        raise ScenarioError(f"{where}: sets flavour {shown(raw['flavour'])} itself; {shown(flavour)} cannot replace it")
    return {**raw, "flavour": flavour}


#: the largest scenario, suite, sweep or case file read (the shipped ones are below 10 kB)
MAX_FILE_BYTES = 1 << 20


def load_toml(path: Path) -> dict:
    """The table of a TOML file; ScenarioError naming the file if it is missing, not a regular file (a folder,
    a device such as /dev/zero, a FIFO: found with stat, before it is opened), larger than MAX_FILE_BYTES,
    unreadable, not UTF-8, malformed, or nested or dotted more deeply than MAX_DEPTH (checked before parsing:
    tomllib takes quadratic time in a dotted key's length and recurses on nesting)."""
    why = not_regular(path)
    if why is not None:
        raise ScenarioError(f"{path}: " + ("no such scenario file" if why == "no such file" else why))
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))   # a FIFO put in its place: no wait
        with open(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ScenarioError(f"{path}: not a regular file, not a scenario file")
            data = fh.read(MAX_FILE_BYTES + 1)
    except PermissionError:
        raise ScenarioError(f"{path}: not readable (permission denied)") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_FILE_BYTES} bytes; a scenario file is a small TOML file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    depth = toml_depth(text)
    if depth > MAX_DEPTH:
        raise ScenarioError(f"{path}: nested too deeply to read ({depth} levels of tables, arrays or dotted keys; "
                            f"at most {MAX_DEPTH})")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: malformed TOML: {exc}") from None
    except RecursionError:  # pragma: no cover - toml_depth refuses such files first
        raise ScenarioError(f"{path}: nested too deeply to read (arrays or tables inside each other)") from None


#: the deepest nesting of a scenario, suite, sweep or case file (brackets and braces inside each other, or parts
#: of one dotted key); the shipped ones reach 4
MAX_DEPTH = 32


def toml_depth(text: str) -> int:
    """The deepest nesting of a TOML text below its top table, counted before parsing (one pass, linear time): a
    table header's parts ([a.b]: 2, [[a.b]]: 3, for the keys below it), the parts of a dotted key (a.b.c = 1: 2
    tables), and the arrays and inline tables open inside a value, outside strings and comments. A lexical bound,
    not a parser: it never says less than the real depth."""
    deepest = base = 0
    cur, value, dots, in_key = 0, 0, 0, True     # the container's level, a value's level, the key's dots
    stack = []                                   # (bracket, cur of the enclosing container)
    line_start = True
    i, n = 0, len(text)

    def skip_string(i):
        quote = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else text[i]
        i += len(quote)
        while i < n and not text.startswith(quote, i):
            i += 2 if quote[0] == '"' and text[i] == "\\" else 1
        return i + len(quote)

    while i < n:
        c = text[i]
        if c in "\"'":
            i = skip_string(i)
            line_start = False
            continue
        if c == "#":
            while i < n and text[i] != "\n":
                i += 1
            continue
        if c == "\n":
            if not stack:                         # a key/value pair ends with its line
                cur, dots, in_key, line_start = base, 0, True, True
            i += 1
            continue
        if c in " \t\r":
            i += 1
            continue
        if c == "[" and line_start and not stack:        # a table header: [a.b] or [[a.b]]
            brackets = 2 if text.startswith("[[", i) else 1
            i += brackets
            parts = 1
            while i < n and text[i] not in "]\n":
                if text[i] in "\"'":
                    i = skip_string(i)
                    continue
                parts += text[i] == "."
                i += 1
            base = cur = parts + brackets - 1
            deepest = max(deepest, base)
            line_start = False
            i += brackets
            continue
        line_start = False
        if in_key:
            if c == ".":
                dots += 1
            elif c == "=":
                value, dots, in_key = cur + dots, 0, False
                deepest = max(deepest, value)
        elif c in "[{":
            stack.append((c, cur))
            cur = value + 1
            deepest = max(deepest, cur)
            if c == "[":
                value = cur                       # its elements
            else:
                in_key, dots = True, 0
        elif c in "]}" and stack:
            _, cur = stack.pop()
            value = cur
        elif c == "," and stack and stack[-1][0] == "{":
            in_key, dots = True, 0
        i += 1
    return deepest


def _resolved(path) -> Path:
    """The path with its links resolved; a loop of symbolic links stays as it is, absolute (reading it then says
    so, naming the file)."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError):     # Python < 3.13 raises RuntimeError for a loop, 3.13 OSError (ELOOP)
        return Path(os.path.abspath(path))


def load_with_base(path, allowed: set, folder: str = "") -> tuple:
    """(absolute path, table) of a TOML file of a format built on a base scenario (a sweep, a
    robustness case set; found like a scenario, under `folder`): only `allowed` keys, and a `base`
    string; ScenarioError naming the key."""
    path = _resolved(resolve(str(path), folder))
    raw = load_toml(path)
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ScenarioError(f"{path}: {unknown_keys(unknown, allowed)}")
    if not isinstance(raw.get("base"), str):
        raise ScenarioError(f"{path}: key 'base': needs the path of a base scenario (a string)")
    return path, raw


def merge(base: dict, top: dict) -> dict:
    """A new table: `top` over `base`, tables merged key by key. The result shares no table with its inputs:
    a sweep merges one overlay into many runs and then sets each run's own values in it (a shared table once
    gave every run of a sweep the last run's plant.seed)."""
    out = {k: merge(v, {}) if isinstance(v, dict) else v for k, v in base.items()}
    for k, v in top.items():
        if isinstance(v, dict):
            out[k] = merge(out[k] if isinstance(out.get(k), dict) else {}, v)
        else:
            out[k] = v
    return out


def load_raw(path: Path, _seen=()) -> dict:
    """The scenario's table with its `base` chain resolved (paths made absolute)."""
    path = _resolved(path)
    if path in _seen:
        raise ScenarioError(f"{path}: `base` chain loops back to this file")
    raw = load_toml(path)
    unknown = sorted(k for k in raw if k not in KEYS)
    if unknown:  # checked per file, so that the message names the file of a `base` chain that has it
        raise ScenarioError(f"{path}: {unknown_keys(unknown, KEYS)}")
    absolutize(raw, path)
    if "base" in raw:
        if not isinstance(raw["base"], str):
            raise ScenarioError(f"{path}: key 'base': expected a string (path of a scenario), got {shown(raw['base'])}")
        parent = load_raw(Path(raw.pop("base")), _seen + (path,))
        parent.pop("name", None)
        raw = merge(parent, raw)
    raw["_file"] = str(path)
    return raw


def base_path(path: Path, base: str) -> Path:
    """The file a `base = "..."` of the file `path` names: relative to that file (with or without
    .toml), else a scenario name found like any scenario (e.g. "paper/base")."""
    near = Path(path).parent / base
    for c in (near, Path(f"{near}.toml")):
        if not_regular(c) is None:
            return _resolved(c)
    try:
        return _resolved(resolve(base))
    except ScenarioError:
        return _resolved(near)  # missing: the loader's message names it


def absolutize(raw: dict, path: Path) -> None:
    """Make the paths of a scenario table absolute: relative to the file `path` (a base may also be a
    scenario name)."""
    for key in ("base", "system", "controller_fmu"):
        if isinstance(raw.get(key), str):
            raw[key] = str(base_path(path, raw[key]) if key == "base" else _resolved(path.parent / raw[key]))
    sets = raw.get("parameter_sets")
    if isinstance(sets, dict):
        for comp, names in sets.items():
            if isinstance(names, list):
                sets[comp] = [str(_resolved(path.parent / n)) if isinstance(n, str) and n.endswith(".ssv") else n
                              for n in names]


def _number(where, key, value, positive=False, lo=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: key {shown(key)}: expected a number, got {type(value).__name__} {shown(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ScenarioError(f"{where}: key {shown(key)}: {shown(v)} is not finite")
    if positive and not v > 0:
        raise ScenarioError(f"{where}: key {shown(key)}: must be > 0, got {shown(v)}")
    if lo is not None and v < lo:
        raise ScenarioError(f"{where}: key {shown(key)}: must be >= {lo}, got {shown(v)}")
    return v


def check_ports(raw: dict, where: str, controller_fmu) -> dict:
    """The scenario's `ports`: role variable (x, f, f_ref, u) -> the controller FMU's own name, optionally with
    its unit ("In2 [mN]", usmforce.cosim.system.parse_port)."""
    from usmforce.cosim.system import CONTROLLER_INTERFACE, parse_port
    ports = raw.get("ports", {})
    if not isinstance(ports, dict):
        raise ScenarioError(f"{where}: key 'ports': expected a table such as {{ x = \"In1\", u = \"Out1\" }}, "
                            f"got {shown(ports)}")
    if ports and controller_fmu is None:
        raise ScenarioError(f"{where}: key 'ports' names a controller FMU's own variables: set controller_fmu too")
    bad = [k for k in ports if k not in CONTROLLER_INTERFACE]
    if bad:
        raise ScenarioError(f"{where}: key 'ports': {unknown_names(bad, CONTROLLER_INTERFACE)} is not a variable of "
                            f"the controller interface ({', '.join(CONTROLLER_INTERFACE)})")
    names = []
    for k, v in ports.items():
        try:
            names.append(parse_port(v)[0])
        except ValueError as exc:
            raise ScenarioError(f"{where}: key 'ports.{k}': {exc}") from None
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ScenarioError(f"{where}: key 'ports': {twice[0]!r} stands for two interface variables")
    return dict(ports)


def _string(where, key, value):
    if not isinstance(value, str):
        raise ScenarioError(f"{where}: key {shown(key)}: expected a string, got {type(value).__name__} {shown(value)}")
    return value


def from_dict(raw: dict, where: str, name: str | None = None) -> Scenario:
    """Check a scenario table (already merged with its base) and build the Scenario."""
    unknown = sorted(k for k in raw if k not in KEYS and not k.startswith("_"))
    if unknown:
        raise ScenarioError(f"{where}: {unknown_keys(unknown, KEYS)}")
    path = Path(raw["_file"]) if "_file" in raw else None
    sc = Scenario(name=paths.check_name(raw.get("name", name or (path.stem if path else "scenario")),
                                        f"{where}: key 'name'"), path=path)
    sc.description = _string(where, "description", raw.get("description", ""))
    system = _system(raw, where)
    if system is not None:
        sc.system = system
    sc.variant = _string(where, "variant", raw.get("variant", DEFAULT_VARIANT))
    if "controller_fmu" in raw:
        sc.controller_fmu = Path(_string(where, "controller_fmu", raw["controller_fmu"]))
    sc.ports = check_ports(raw, where, sc.controller_fmu)
    sc.parameter_sets = _parameter_sets(raw, where)
    sc.overrides = _overrides(raw, where)
    _timing(sc, raw, where)
    _interventions(sc, raw, where)
    sc.metrics_window = _metrics_window(raw, where, sc.stop_time)
    if "settle_band" in raw:
        sc.settle_band = _number(where, "settle_band", raw["settle_band"], positive=True)
    _outputs(sc, raw, where)
    return sc


def _system(raw: dict, where: str):
    """The SSP folder the keys 'system' or 'flavour' pick (None: the default)."""
    system = Path(_string(where, "system", raw["system"])) if "system" in raw else None
    if "flavour" in raw:
        flavour = raw["flavour"]
        if flavour not in FLAVOURS:
            raise ScenarioError(f"{where}: key 'flavour': {shown(flavour)}; use {' or '.join(map(repr, FLAVOURS))}")
        if "system" in raw:
            raise ScenarioError(f"{where}: keys 'system' and 'flavour' both given: 'flavour' picks the system "
                                f"(./ssp or ./ssp/native); give one of them")
        system = system_of(flavour)
    return system


def _parameter_sets(raw: dict, where: str) -> dict:
    """parameter_sets: component -> list of .ssv names."""
    sets = raw.get("parameter_sets", {})
    if not isinstance(sets, dict):
        raise ScenarioError(f"{where}: key 'parameter_sets': expected a table component -> list of .ssv names")
    for comp, names in sets.items():
        if comp not in COMPONENT_TABLES:
            raise ScenarioError(f"{where}: key 'parameter_sets.{comp}': unknown component; use {', '.join(COMPONENT_TABLES)}")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ScenarioError(f"{where}: key 'parameter_sets.{comp}': expected a list of strings, got {shown(names)}")
    return {c: list(n) for c, n in sets.items()}


def _overrides(raw: dict, where: str) -> dict:
    """The parameter values of the component tables [plant], [controller], [reference] (a reference shape by name)."""
    from usmforce.plant.reference import SHAPES
    overrides = {}
    for comp in COMPONENT_TABLES:
        table = raw.get(comp, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{where}: key {shown(comp)}: expected a table of parameter values, got {shown(table)}")
        values = {}
        for k, v in table.items():
            if comp == "reference" and k == "shape" and isinstance(v, str):
                if v not in SHAPES:
                    raise ScenarioError(f"{where}: key 'reference.shape': unknown shape {shown(v)}; use {', '.join(SHAPES)}")
                v = SHAPES[v]
            values[k] = _number(where, f"{comp}.{k}", v)
        if values:
            overrides[comp] = values
    return overrides


def _timing(sc: Scenario, raw: dict, where: str) -> None:
    """stop_time, step_size (a divisor of it) and the master order."""
    sc.stop_time = _number(where, "stop_time", raw.get("stop_time", 10.0), positive=True)
    sc.step_size = _number(where, "step_size", raw.get("step_size", 1e-3), positive=True)
    n = sc.stop_time / sc.step_size
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ScenarioError(f"{where}: key 'step_size': {shown(sc.step_size)} s does not divide stop_time = {shown(sc.stop_time)} s")
    sc.mode = _string(where, "mode", raw.get("mode", "gauss-seidel"))
    if sc.mode not in ("gauss-seidel", "jacobi"):
        raise ScenarioError(f"{where}: key 'mode': {shown(sc.mode)}; use 'gauss-seidel' or 'jacobi'")


def _interventions(sc: Scenario, raw: dict, where: str) -> None:
    """What the master does to the loop: command_delay, zero_start, dropout (communication points)."""
    delay = raw.get("command_delay", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ScenarioError(f"{where}: key 'command_delay': expected a whole number of samples >= 0, got {shown(delay)}")
    sc.command_delay = delay
    zs = raw.get("zero_start", False)
    if not isinstance(zs, bool):
        raise ScenarioError(f"{where}: key 'zero_start': expected true or false, got {shown(zs)}")
    sc.zero_start = zs
    drops = raw.get("dropout", [])
    if not isinstance(drops, list):
        raise ScenarioError(f"{where}: key 'dropout': expected a list of times in seconds, got {shown(drops)}")
    steps = []
    for d in drops:
        t = _number(where, "dropout", d, lo=0.0)
        k = round(t / sc.step_size)
        if abs(k * sc.step_size - t) > 1e-9 * max(1.0, t) or t > sc.stop_time + 1e-12:
            raise ScenarioError(f"{where}: key 'dropout': {shown(t)} s is not a communication point "
                                f"(a multiple of step_size = {shown(sc.step_size)} s within 0 .. stop_time = {shown(sc.stop_time)} s)")
        steps.append(t)
    sc.dropout = tuple(steps)


def _metrics_window(raw: dict, where: str, stop_time: float) -> tuple:
    """metrics_window [t0, t1] within the run (default from min(2 s, half the run) to its end)."""
    window = raw.get("metrics_window", [min(2.0, stop_time / 2), stop_time])
    if not (isinstance(window, list) and len(window) == 2):
        raise ScenarioError(f"{where}: key 'metrics_window': expected [t0, t1] in seconds, got {shown(window)}")
    t0, t1 = (_number(where, "metrics_window", w, lo=0.0) for w in window)
    if not t0 < t1 <= stop_time + 1e-12:
        raise ScenarioError(f"{where}: key 'metrics_window': need 0 <= t0 < t1 <= stop_time = {stop_time}, got {shown(window)}")
    return (t0, t1)


def _outputs(sc: Scenario, raw: dict, where: str) -> None:
    """roles (role -> component name) and record (the 'component.output' columns)."""
    roles = raw.get("roles", {})
    if not isinstance(roles, dict) or any(r not in COMPONENT_TABLES or not isinstance(n, str) for r, n in roles.items()):
        raise ScenarioError(f"{where}: key 'roles': expected a table role -> component name with roles "
                            f"{', '.join(COMPONENT_TABLES)}, got {shown(roles)}")
    sc.roles = dict(roles)
    if "record" in raw:
        rec = raw["record"]
        if not isinstance(rec, list) or not all(isinstance(r, str) and "." in r for r in rec):
            raise ScenarioError(f"{where}: key 'record': expected a list of 'component.output' strings, got {shown(rec)}")
        sc.record = list(rec)


def dropout_steps(sc: Scenario) -> list:
    """The communication-point indices k of the scenario's dropout times."""
    return [round(t / sc.step_size) for t in sc.dropout]


def load(path: Path) -> Scenario:
    path = Path(path)
    raw = load_raw(path)
    return from_dict(raw, str(path))


def resolve(name_or_path: str, folder: str = "") -> Path:
    """A scenario/suite/sweep path: as given, or found in ./scenarios or the shipped scenarios
    (under `folder`, with or without .toml). One name form works everywhere: `layers`,
    `sweeps/layers` and `scenarios/sweeps/layers.toml` (as written from a checkout's root) name the
    same sweep from any folder. An unknown name gets the close matches among the known ones."""
    p = Path(name_or_path)
    toml = Path(f"{name_or_path}.toml")  # not with_suffix: "scurve_0.75Hz" has a dot of its own
    roots = paths.scenario_dirs()
    dirs = [d / folder for d in roots]
    candidates = [p, toml] + [c for d in dirs for c in (d / p, d / toml)]
    if not p.is_absolute() and len(p.parts) > 1:
        inner = Path(*p.parts[1:]) if p.parts[0] == "scenarios" else p
        candidates += [c for d in roots for c in (d / inner, d / f"{inner}.toml")]
    for c in candidates:
        if not_regular(c) is None:
            return c
    why = not_regular(p)
    if not why.startswith("no such file"):     # there, but not a file to read (a folder, a FIFO, a loop)
        raise ScenarioError(f"{name_or_path}: {why}")
    known = sorted({str(f.relative_to(d).with_suffix("")) for d in dirs if d.is_dir() for f in d.rglob("*.toml")})
    near = difflib.get_close_matches(str(p.with_suffix("")) if p.suffix == ".toml" else str(p), known, n=3, cutoff=0.5)
    hint = f"; did you mean {' or '.join(map(repr, near))}?" if near else ""
    listing = f" ({len(known)} known: {', '.join(known[:12])}{', ...' if len(known) > 12 else ''})" if known else ""
    raise ScenarioError(f"{name_or_path}: no such file (looked in ., {', '.join(str(d) for d in dirs)}){hint}{listing}")


def to_table(sc: Scenario) -> dict:
    """A Scenario as the table `from_dict` reads (so that changes go through the same checks)."""
    raw = {"name": sc.name, "description": sc.description, "system": str(sc.system), "variant": sc.variant,
           "parameter_sets": copy.deepcopy(sc.parameter_sets), "stop_time": sc.stop_time,
           "step_size": sc.step_size, "mode": sc.mode, "command_delay": sc.command_delay,
           "zero_start": sc.zero_start, "dropout": list(sc.dropout), "metrics_window": list(sc.metrics_window)}
    for comp, values in sc.overrides.items():
        raw[comp] = dict(values)
    if sc.controller_fmu is not None:
        raw["controller_fmu"] = str(sc.controller_fmu)
    if sc.ports:
        raw["ports"] = dict(sc.ports)
    if sc.settle_band is not None:
        raw["settle_band"] = sc.settle_band
    if sc.record is not None:
        raw["record"] = list(sc.record)
    if sc.roles:
        raw["roles"] = dict(sc.roles)
    if sc.path is not None:
        raw["_file"] = str(sc.path)
    return raw
