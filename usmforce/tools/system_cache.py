"""The built system for commands run outside a build: check-controller and compare need the plant's and the
reference's FMUs and an SSD, which `usmforce build` writes into the folder it runs in. From any other folder (a
controller's own, a fresh one after `pip install`), `use_cached_system` builds them once into the user's private
cache, `<cache_dir>/system-<version>-<digest of the FMU sources>/` (the digest changes with the sources, so an
upgrade builds again), and points usmforce.paths.system_home there for this process and its workers."""
from __future__ import annotations

import fcntl
import hashlib
import os
import subprocess
import sys
from pathlib import Path

from usmforce import paths
from usmforce.errors import UsmforceError
from usmforce.version import __version__

DONE = ".built"    # written into the cached folder when its build ended well


def digest() -> str:
    """sha256 over what the build makes the system from: the FMU-side sources, the build layer's modules and
    C templates (usmforce.builder) and `usmforce build`'s own (usmforce.tools)."""
    h = hashlib.sha256()
    tools = Path(__file__).resolve().parent
    build = paths.PACKAGE / "builder"
    files = [f for pkg in paths.FMU_PACKAGES for f in paths.fmu_sources(pkg)]
    files += sorted(build.glob("*.py")) + sorted((build / "templates").glob("*"))
    files += sorted(tools.glob("*.py")) + sorted((tools / "templates").glob("*"))
    files += sorted((paths.PACKAGE / "ssp").glob("*.py"))
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def workspace_built() -> bool:
    return (paths.workspace() / "ssp" / "SystemStructure.ssd").is_file() and \
        (paths.workspace() / "ssp" / "resources" / "USMPlant.fmu").is_file()


def use_cached_system(echo=print) -> Path | None:
    """None if the workspace holds a built system (./ssp: the usual case in a checkout); else the cached system's
    folder, built there first if needed (under a lock: two commands build it once), now paths.system_home."""
    if workspace_built() or os.environ.get(paths.SYSTEM_ENV):
        return None
    home = paths.cache_dir() / f"system-{__version__}-{digest()}"
    home.mkdir(parents=True, exist_ok=True)
    with open(home / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (home / DONE).is_file():
            echo(f"no usmforce build in {paths.workspace()}: building the system once into {home} (a minute or two)")
            log = home / "build.log"
            with open(log, "w") as out:
                proc = subprocess.run([sys.executable, "-m", "usmforce.cli", "build"], cwd=home, stdout=out,
                                      stderr=subprocess.STDOUT)
            if proc.returncode != 0:
                raise UsmforceError(f"building the system into {home} failed (exit {proc.returncode}); its output: "
                                    f"{log}")
            (home / DONE).touch()
    os.environ[paths.SYSTEM_ENV] = str(home)
    return home
