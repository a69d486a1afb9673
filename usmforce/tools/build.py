"""`usmforce build`: the FMUs of every flavour (usmforce.builder), their SSP archives (usmforce.ssp.write)
and the master's compiled stepping loop (usmforce.cosim.native_loop), one line per output."""
from __future__ import annotations

from pathlib import Path

from usmforce import paths
from usmforce.builder import native, pythonfmu_flavour
from usmforce.builder.pythonfmu_flavour import remove_stale
from usmforce.builder.versions import VERSIONS
from usmforce.errors import UsageError, UsmforceError, close_matches


def build_flavours(dest: Path, only: list[str] | None = None, flavour: str = "both") -> list[str]:
    """The pythonfmu FMUs into dest and their SSP into ./ssp; the native FMUs of each FMI version into
    dest/<version.folder> (dest/native: FMI 2.0, dest/fmi3: FMI 3.0) and their SSP into
    ./ssp/<version.folder> (the same SSDs and .ssv sets, components the version's FMUs), one line per
    platform whose cross compiler is missing; the master's compiled stepping loop in the user's cache.
    With flavour "both" a missing C compiler skips the native flavour with a note."""
    from usmforce.ssp.write import build_archive
    known = [s.model for s in pythonfmu_flavour.specs()]
    unknown = [m for m in only or () if m not in known]
    if unknown:
        raise UsageError(f"--only: no model {unknown[0]!r}{close_matches(unknown[0], known)}")
    lines = []
    if flavour in ("python", "both"):
        lines += [f"built {p}" for p in pythonfmu_flavour.build(dest, only)]
        lines.append(f"built {build_archive(dest)}")
    if flavour in ("native", "both"):
        if native.compiler() is None:
            if flavour == "native":
                raise UsmforceError("the native flavour needs a C compiler: install gcc (or set CC)")
            return lines + ["native flavour skipped: no C compiler (install gcc or set CC to build fmus/native/)"]
        have = native.native_models()
        picked = None if not only else [m for m in only if m in have]
        if picked == []:
            return lines
        for version in VERSIONS.values():   # FMI 2.0, then FMI 3.0
            folder = dest / version.folder
            built = native.build(version, folder, picked)
            lines += [f"built {p}" for p in built] + version.missing()
            if not only:
                remove_stale(folder, {p.name for p in built})
            lines.append(f"built {build_archive(folder, paths.ssp_dir() / version.folder)}")
        from usmforce.cosim import native_loop   # the compiled stepping loop of the master, in the user's cache
        if native_loop.SOURCE.is_file():
            lines.append(f"built {native_loop.build_library()}")
        else:
            lines.append(f"compiled loop not built: {native_loop.SOURCE} is not installed (the master runs its Python loop)")
        lines += [f"no native FMU of {m}: it has no C core in controller_fmu/c/" for m in native.missing_cores()
                  if not only or m in only]
    return lines
