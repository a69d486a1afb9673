"""One place for the project's paths.

Two kinds of place:

- **Shipped, read-only**: the scenario files (`scenarios/`) and the FMU-side source folders the
  build copies into every FMU (`usmforce.runtime`, `usmforce.plant`, `usmforce.controllers`). In
  a source checkout (or an editable install) they are the checkout's folders `scenarios/`,
  `fmu_runtime/`, `plant_fmu/`, `controller_fmu/`; in an installed wheel they are package data.
- **The workspace**, where every output goes: `fmus/` (built FMUs), `ssp/` (the generated SSD
  and .ssv sources and the .ssp archive), `results/`. The workspace is the current directory
  (or the folder a command's `--out`/`--dest` names); nothing is ever written into the installed
  package or into a checkout the user is not standing in.

A scenario name such as `paper/base` is looked up in the workspace's `scenarios/` first (a
user's own or edited copy; `usmforce init` makes one), then in the shipped scenarios.
"""
from __future__ import annotations

import importlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent

#: The source checkout this package runs from (its pyproject.toml and FMU-side folders beside
#: usmforce/), or None for an installed wheel.
CHECKOUT = PACKAGE.parent if (PACKAGE.parent / "pyproject.toml").is_file() and \
    (PACKAGE.parent / "fmu_runtime").is_dir() else None

#: The FMU-side packages: installed name under `usmforce` -> folder of the source checkout.
#: Every FMU ships "runtime" and the package of its model.
FMU_PACKAGES = {"runtime": "fmu_runtime", "plant": "plant_fmu", "controllers": "controller_fmu"}

ARCHIVE = "usmforce.ssp"


#: the longest name of a run, suite or scenario, in UTF-8 bytes: a name is a folder's name (with the project's
#: hidden siblings such as .NAME.partial-<pid>-<random> far below the file systems' 255 bytes)
MAX_NAME_BYTES = 128


def check_name(name, where: str) -> str:
    """`name` if it can name a results folder, else ScenarioError "<where>: <name>: <why>" (exit 2). The one
    rule for run names, suite run ids, `--name` and a scenario's `name`: one path component (no '/' or '\\'),
    not empty, not '.' or '..' nor starting with '.' (the project's hidden folders), not ending in '.failed' (a
    failed run's folder), printable, at most MAX_NAME_BYTES bytes."""
    from usmforce.errors import ScenarioError, shown
    if not isinstance(name, str):
        why = f"expected a string, got {type(name).__name__}"
    elif not name:
        why = "is empty"
    elif name in (".", ".."):
        why = "is not a folder name of its own"
    elif "/" in name or "\\" in name or (os.altsep and os.altsep in name):
        why = "contains a path separator ('/' or '\\'); a name is one folder name, not a path"
    elif not name.isprintable():
        why = "contains a control character"
    elif name.startswith("."):
        why = "starts with '.' (the names of usmforce's hidden temporary folders)"
    elif name.endswith(".failed"):
        why = "ends in '.failed' (the folder of a failed run of another name)"
    elif len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        why = f"is longer than {MAX_NAME_BYTES} bytes"
    else:
        return name
    raise ScenarioError(f"{where}: {shown(name, 60)} is not a usable name: {why}")


def workspace() -> Path:
    """The folder outputs go to: the current directory."""
    return Path.cwd()


#: the folder whose fmus/ and ssp/ the system comes from when it is not the workspace (set by
#: usmforce.tools.system_cache.use_cached_system for check-controller and compare run outside a build)
SYSTEM_ENV = "USMF_SYSTEM_HOME"


def system_home() -> Path:
    """The folder whose fmus/ and ssp/ hold the built system: $USMF_SYSTEM_HOME if set, else the workspace."""
    home = os.environ.get(SYSTEM_ENV)
    return Path(home) if home else workspace()


def fmu_dir() -> Path:
    """Where `usmforce build` writes the FMUs and where runs look for them: ./fmus (system_home)."""
    return system_home() / "fmus"


def ssp_dir() -> Path:
    """The generated SSD/.ssv sources and the .ssp archive: ./ssp (system_home)."""
    return system_home() / "ssp"


def native_built() -> bool:
    """Whether ./ssp/native holds the native flavour's FMUs (`usmforce build` with a C compiler)."""
    return (ssp_dir() / "native" / "resources" / "USMPlant.fmu").is_file()


def results_dir(*parts: str) -> Path:
    """./results, or a folder below it."""
    return workspace().joinpath("results", *parts)


def shipped_scenarios() -> Path:
    """The scenario files shipped with the package (the checkout's scenarios/ in a checkout)."""
    packaged = PACKAGE / "scenarios"
    if packaged.is_dir():
        return packaged
    if CHECKOUT is not None:
        return CHECKOUT / "scenarios"
    from usmforce.errors import MissingDataError
    raise MissingDataError(f"{packaged}: the installed package has no scenarios (a broken install?)")


def scenario_dirs() -> list[Path]:
    """Where scenario names are looked up, in order: ./scenarios (if any), then the shipped ones."""
    out = []
    local = workspace() / "scenarios"
    if local.is_dir():
        out.append(local)
    shipped = shipped_scenarios()
    if not out or out[0].resolve() != shipped.resolve():
        out.append(shipped)
    return out


def fmu_package_dir(package: str) -> Path:
    """The source folder of an FMU-side package ("runtime", "plant", "controllers")."""
    if package not in FMU_PACKAGES:
        raise KeyError(f"{package!r} is not an FMU-side package; known: {', '.join(FMU_PACKAGES)}")
    return Path(importlib.import_module(f"usmforce.{package}").__file__).resolve().parent


def fmu_sources(package: str) -> list[Path]:
    """The files of an FMU-side package the build ships (byte for byte): its Python modules and
    their data (controller_fmu/tuned.json)."""
    folder = fmu_package_dir(package)
    return sorted([*folder.glob("*.py"), *folder.glob("*.json")])


def cache_dir() -> Path:
    """The user's private cache of compiled code: $XDG_CACHE_HOME/usmforce, else ~/.cache/usmforce. Never
    the working folder: code found there is not run (usmforce.cosim.native_loop checks the owner and mode)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "usmforce"


def native_loop_library(tag: str) -> Path:
    """The compiled stepping loop (usmforce.cosim.native_loop), built by `usmforce build` (or on first use
    with loop="compiled") into the user's private cache: <cache_dir>/usmforce_loop-<tag>.so, `tag` a hash
    of its C source and compiler flags (a changed source gets a new file)."""
    return cache_dir() / f"usmforce_loop-{tag}.so"
