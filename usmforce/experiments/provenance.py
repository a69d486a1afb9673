"""What made a result: versions, commit, FMU hashes, resolved parameters, seeds, master options.

Every results folder of a run (`usmforce run`, each run of a suite or a batch, `usmforce.simulate`
with `out=`) holds:

- `provenance.json`: the usmforce version, the git commit of the source tree (and whether it had
  uncommitted changes) if it is a git checkout, Python, fmpy and pythonfmu versions, the scenario
  (file, its sha256, every setting), the master's mode, step and timing options, and per
  component: the FMU file, its sha256, model name, GUID and version, and the value of every
  parameter as the run used it (the FMU's start value unless the SSD's bindings, a parameter set or
  an override set it), and the seeds (every parameter whose name ends in `seed`).
- `columns.json`: the unit of every column of `timeseries.csv`, from the FMUs' modelDescription.
"""
from __future__ import annotations

from usmforce import paths
from usmforce.fmi.fmu import INTEGER_TYPES, REAL_TYPES

import functools
import hashlib
import os
import platform
import subprocess
import sys
from pathlib import Path



def _file_key(path: Path):
    st = os.stat(path)
    return str(Path(path).resolve()), st.st_size, st.st_mtime_ns


@functools.lru_cache(maxsize=64)
def _sha256_cached(key) -> str:
    h = hashlib.sha256()
    with open(key[0], "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256(path: Path) -> str:
    """sha256 of a file (cached by path, size and modification time)."""
    return _sha256_cached(_file_key(path))


@functools.lru_cache(maxsize=64)
def _model_cached(key) -> dict:
    from fmpy import read_model_description
    md = read_model_description(key[0])
    variables = {v.name: {"causality": v.causality, "type": v.type, "unit": v.unit,
                          "start": v.start} for v in md.modelVariables}
    return {"model": md.modelName, "guid": md.guid, "version": getattr(md, "version", None), "variables": variables,
            "flavour": flavour_of_tool(md.generationTool or "")}


def flavour_of_tool(tool: str) -> str:
    """The FMU flavour its generationTool names, by the names the --flavour option uses: "native" (usmforce's C
    build), "python" (pythonfmu), else the tool."""
    return "native" if tool.startswith("usmforce") else "python" if tool.startswith("PythonFMU") else tool or "unknown"


def flavour(components_info: dict) -> str:
    """The flavours of a run's FMUs (components(...)), e.g. "native" or "native + python"."""
    return " + ".join(sorted({c.get("flavour", "unknown") for c in components_info.values()})) or "unknown"


def model_info(fmu: Path) -> dict:
    """Model name, GUID, version and variables (causality, type, unit, start) of an FMU (cached)."""
    return _model_cached(_file_key(fmu))


def _start(v: dict):
    s = v["start"]
    if s is None:
        return None
    if v["type"] in REAL_TYPES:
        return float(s)
    if v["type"] in INTEGER_TYPES + ("Enumeration",):
        return int(s)
    if v["type"] == "Boolean":
        return s in ("true", "1", True)
    return s


def parameters(spec) -> dict:
    """Every parameter of one component (a master ComponentSpec) as the run sets it: its FMU's start
    value unless the SSD's bindings, a parameter set or an override set it."""
    info = model_info(spec.fmu)
    params = {n: _start(v) for n, v in info["variables"].items() if v["causality"] == "parameter"}
    params.update({n: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and
                       info["variables"].get(n, {}).get("type") in REAL_TYPES else v)
                   for n, v in spec.parameters.items()})
    return params


def components(specs) -> dict:
    """Per component of a run (master ComponentSpecs): FMU, sha256, model, resolved parameters, units."""
    out = {}
    for s in specs:
        info = model_info(s.fmu)
        params = parameters(s)
        out[s.name] = {"fmu": Path(s.fmu).name, "sha256": sha256(s.fmu), "model": info["model"],
                       "guid": info["guid"], "version": info["version"], "flavour": info["flavour"], "parameters": params,
                       "units": {n: v["unit"] for n, v in info["variables"].items() if v["unit"]}}
    return out


@functools.lru_cache(maxsize=1)
def git_state() -> dict | None:
    """{"commit", "dirty"} of the source checkout, or None for an installed wheel, a tree that is not a git
    checkout, or no git. Asked once per process (two git calls: a batch's worker records it with every run)."""
    if paths.CHECKOUT is None:
        return None
    try:
        commit = subprocess.run(["git", "-C", str(paths.CHECKOUT), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10)
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(paths.CHECKOUT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip()) if dirty.returncode == 0 else None}
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict:
    from usmforce.version import __version__
    out = {"usmforce": __version__, "python": platform.python_version(), "platform": platform.platform()}
    for mod in ("fmpy", "pythonfmu", "numpy"):
        m = sys.modules.get(mod)
        if m is None:
            try:
                m = __import__(mod)
            except ImportError:  # pragma: no cover
                continue
        out[mod] = getattr(m, "__version__", None)
    return out


def scenario_settings(sc) -> dict:
    """Every setting of a Scenario, JSON-able (paths as strings)."""
    path = Path(sc.path) if sc.path else None
    return {"name": sc.name, "file": str(path) if path else None,
            "file_sha256": sha256(path) if path and path.is_file() else None,
            "system": str(sc.system), "variant": sc.variant,
            "controller_fmu": str(sc.controller_fmu) if sc.controller_fmu else None,
            "parameter_sets": sc.parameter_sets, "overrides": sc.overrides, "stop_time": sc.stop_time,
            "step_size": sc.step_size, "mode": sc.mode, "command_delay": sc.command_delay,
            "zero_start": sc.zero_start, "dropout": list(sc.dropout), "metrics_window": list(sc.metrics_window),
            "settle_band": sc.settle_band, "record": sc.record, "roles": sc.roles}


def record(sc, meta: dict) -> dict:
    """The provenance.json document of a run (meta: the master Result's meta)."""
    comps = meta.get("components", {})
    seeds = {f"{c}.{n}": v for c, info in comps.items() for n, v in info["parameters"].items()
             if n.lower().endswith("seed")}
    return {"usmforce": versions(), "git": git_state(), "scenario": scenario_settings(sc),
            "master": {"mode": sc.mode, "step_size": sc.step_size, "start": meta.get("start", 0.0),
                       "stop_time": sc.stop_time, "command_delay": sc.command_delay, "zero_start": sc.zero_start,
                       "dropout": list(sc.dropout), "delays": meta.get("delays", {}),
                       "u_limit": meta.get("u_limit")},
            "seeds": seeds, "components": comps}


def column_units(names, meta: dict) -> dict:
    """column name -> unit ("" when the variable has none), for timeseries.csv."""
    comps = meta.get("components", {})
    out = {}
    for n in names:
        if n == "time":
            out[n] = "s"
            continue
        comp, _, var = n.partition(".")
        out[n] = comps.get(comp, {}).get("units", {}).get(var, "")
    return out


def input_hashes(sc, folder=None, desc=None) -> dict:
    """file -> sha256 of every file a run of the scenario reads besides its table: the SSD of its variant, the
    FMUs and .ssv sets it names (the SSD's bindings, the parameter sets, a controller_fmu), an .ssp archive as a
    whole. Files inside the system are named relative to it. A resumed batch reuses a finished run only if these
    equal the ones recorded with it (usmforce.batch.results). folder, desc: the scenario's open SSP folder and its
    system description when the caller resolved it (usmforce.experiments.run.plan), else they are read here."""
    system = Path(sc.system)
    files = {}
    if system.is_file():
        files[str(system)] = system
    elif folder is None:
        from usmforce.ssp.read import SspFolder
        with SspFolder(system) as opened:
            return input_hashes(sc, opened, opened.ssd(sc.variant if sc.controller_fmu is None else None))
    else:
        files[str(desc.path)] = desc.path
        for comp in desc.components.values():
            files[str(comp.source)] = comp.source
            files.update({str(p): Path(p) for p in comp.origins.values()})
        for names in sc.parameter_sets.values():
            for n in names:
                p = Path(n) if n.endswith(".ssv") else folder.root / "resources" / f"{n}.ssv"
                files[str(p)] = p
    if sc.controller_fmu is not None:
        files[str(sc.controller_fmu)] = Path(sc.controller_fmu)
    out = {}
    for key, p in sorted(files.items()):
        label = os.path.relpath(key, system) if not system.is_file() and Path(key).resolve().is_relative_to(
            system.resolve()) else key
        try:
            out[label] = sha256(p)
        except OSError:
            out[label] = None     # missing: the run itself says so
    return out
