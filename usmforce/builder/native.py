"""The native (C99) flavour of the FMUs, FMI 2.0 or FMI 3.0: the build (the generated C is
usmforce.builder.native_sources, the modelDescription usmforce.builder.description, what differs between
the FMI versions usmforce.builder.versions).

Every native FMU is generated from the SAME variable tables as its pythonfmu twin
(`usmforce.plant.stage.VARIABLES`, `usmforce.plant.reference.VARIABLES`, each law module's
`VARIABLES` in `usmforce.controllers.LAWS`): names, value references (the table index), units,
start values, descriptions and the range checks are written out here, never kept twice. The
modelDescription is written from the same tables (the text the pythonfmu slave class writes, with the
native capabilities and the source files, for FMI 2.0; the same interface in FMI 3.0's form).

`build(version, dest, only)` per model writes into the FMU's `sources/` (flat: every file the model needs)
- `<MODEL>_params.h`: the struct of the model's parameters (`params_header`);
- `usmf_id.h`: the model identifier, the prefix of every external name (`id_header`);
- `<MODEL>_model.c`: the variable table (value reference, start, bounds, check texts), the
  parameter loader and the binding of the model core to the shared FMI layer (`model_source`);
- the shared FMI layer and helpers (fmu_runtime/c/), the version's layer (usmf_fmi2.c, usmf_fmi3.c) and
  headers, the model core (plant_fmu/c/ or controller_fmu/c/); for FMI 3.0 sources/buildDescription.xml;
then compiles `sources/*.c` (gcc -std=c99 -O2 -fPIC -ffp-contract=off, no -ffast-math; one object
per file) into the version's binaries folder of each platform whose compiler is there: FMI 2.0
binaries/linux64/<MODEL>.so and binaries/win64/<MODEL>.dll (mingw-w64 x86_64-w64-mingw32-gcc: the
same flags less -fPIC, linked against KERNEL32.dll and msvcrt.dll only, no PE time stamp); FMI 3.0
binaries/x86_64-linux, aarch64-linux (aarch64-linux-gnu-gcc) and x86_64-windows; and zips
`<dest>/<MODEL>.fmu` (default ./fmus/native, ./fmus/fmi3), reproducibly (entries sorted,
modelDescription.xml first, dates 1980-01-01, GUID from the content). See docs/native.md.

    python -m usmforce.builder.native [--fmi 2|3] [--dest DIR] [--only MODEL ...] [--headers DIR]
"""
from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Optional

from usmforce import paths
from usmforce.builder.description import GUID_PLACEHOLDER
from usmforce.builder.native_sources import RUNTIME_FILES, NativeSpec, id_header, model_source, params_header, \
    runtime_dir, specs
from usmforce.builder.reproducible import ZIP_DATE, build_time, content_guid
from usmforce.builder.versions import CFLAGS, FMI2, FMI3, HOST, LDFLAGS, VERSIONS, FmiVersion, Platform
from usmforce.files import atomic_write_bytes

__all__ = ["CFLAGS", "LDFLAGS", "FMI2", "FMI3", "VERSIONS", "FmiVersion", "Platform", "build", "compile_model",
           "build_one", "compiler", "default_dest", "missing_cores", "native_models", "specs", "stage_sources",
           "write_headers"]


# ---- staging, compiling, zipping ----------------------------------------------------------------
def compiler() -> str | None:
    """The C compiler the build uses: $CC, else gcc, else cc; None if there is none."""
    return HOST.compiler()


def stage_sources(spec: NativeSpec, where: Path, guid: str, version: FmiVersion = FMI2) -> list[str]:
    """Write every C file the model needs for the FMI version into `where` (flat), and the version's
    build description if it has one; return their names, sorted."""
    where.mkdir(parents=True, exist_ok=True)
    rdir = runtime_dir()
    for name in RUNTIME_FILES + (version.layer,):
        shutil.copyfile(rdir / name, where / name)
    for name in version.headers:
        shutil.copyfile(rdir / version.prefix / name, where / name)
    if version.licence:
        shutil.copyfile(rdir / version.prefix / version.licence[0], where / version.licence[1])
    for name in spec.core_files:
        shutil.copyfile(spec.core_dir / name, where / name)
    (where / "usmf_id.h").write_text(id_header(spec.model))
    (where / f"{spec.model}_params.h").write_text(params_header(spec.model, spec.variables))
    (where / f"{spec.model}_model.c").write_text(model_source(spec, guid))
    names = sorted(p.name for p in where.iterdir())
    if version.build_description is not None:
        (where / "buildDescription.xml").write_bytes(version.build_description(spec.model, names))
        names = sorted(names + ["buildDescription.xml"])
    return names


def compile_model(sources: Path, out: Path, model: str, platform: Optional[Platform] = None) -> None:
    """<cc> <platform's flags> -c sources/<each>.c, then link into `out` (default platform: linux64).

    No object is shared between models: each model's objects carry its own external names
    (usmf_id.h, fmu_runtime/c/usmf_ns.h).
    """
    platform = platform or FMI2.platforms()[0]
    cfiles = sorted(p.name for p in sources.glob("*.c"))
    objdir = sources.parent / f"obj_{platform.name}"
    objdir.mkdir(exist_ok=True)
    objs = []
    for c in cfiles:
        obj = objdir / (c[:-2] + ".o")
        rel = f"{objdir.name}/{obj.name}"
        cmd = [platform.cc, *platform.cflags, "-I", sources.name, "-c", "-o", rel, f"{sources.name}/{c}"]
        proc = subprocess.run(cmd, cwd=sources.parent, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {model} for {platform.name} failed ({' '.join(cmd)}):\n{proc.stderr}")
        if proc.stderr.strip():
            raise RuntimeError(f"compiling {model} for {platform.name}: warnings (the build is warning-free):\n"
                               f"{proc.stderr}")
        objs.append(rel)
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [platform.cc, "-o", str(out.resolve()), *objs, *platform.ldflags]
    proc = subprocess.run(cmd, cwd=sources.parent, capture_output=True, text=True)
    if proc.returncode != 0 or proc.stderr.strip():
        raise RuntimeError(f"linking {model} for {platform.name} failed ({' '.join(cmd)}):\n{proc.stderr}")


def build_one(spec: NativeSpec, dest: Path, version: FmiVersion = FMI2, stamp: Optional[str] = None,
              targets: Optional[list[Platform]] = None) -> Path:
    """The native FMU of `spec` for the FMI version into dest/<MODEL>.fmu: stage the sources, describe,
    compile for `targets` (default: the version's platforms on this machine), zip reproducibly."""
    stamp = stamp or build_time()
    targets = version.platforms() if targets is None else targets
    it = spec.interface()
    with tempfile.TemporaryDirectory(prefix=f"usmforce_native_{spec.model}_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        # the GUID: from the sources and the modelDescription, both with the placeholder GUID
        names = stage_sources(spec, src, GUID_PLACEHOLDER, version)
        md = version.describe(it, names, stamp)
        guid = content_guid([("modelDescription.xml", md)] + [(f"sources/{n}", (src / n).read_bytes()) for n in names])
        shutil.rmtree(src)
        names = stage_sources(spec, src, guid, version)
        md = version.describe(it, names, stamp, guid)
        entries = [("modelDescription.xml", md)]
        for platform in targets:
            rel = f"binaries/{platform.name}/{spec.model}{platform.suffix}"
            compile_model(src, tmp / rel, spec.model, platform)
            entries.append((rel, (tmp / rel).read_bytes()))
        entries += [(f"sources/{n}", (src / n).read_bytes()) for n in names]
        order = [entries[0]] + sorted(entries[1:])
        dest.mkdir(parents=True, exist_ok=True)
        fmu = dest / f"{spec.model}.fmu"
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for name, data in order:
                info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
                info.create_system = 3
                zf.writestr(info, data)
        atomic_write_bytes(fmu, buf.getvalue())
    return fmu


def default_dest(version: FmiVersion = FMI2) -> Path:
    """fmus/<version.folder>/ of the workspace (usmforce.paths.workspace(): the current directory), beside
    the pythonfmu build's fmus/: fmus/native/ (FMI 2.0), fmus/fmi3/."""
    return paths.workspace() / "fmus" / version.folder


def build(version: FmiVersion = FMI2, dest: Optional[Path] = None, only: Optional[list[str]] = None, *,
          stamp: Optional[str] = None) -> list[Path]:
    """Build the native FMUs of the FMI version into `dest` (default default_dest(version)); `only`: these
    model names.

    Models: USMPlant, ForceReference and every law of usmforce.controllers.LAWS whose C core is in
    controller_fmu/c/. Returns the FMU paths in build order. `stamp`: the generationDateAndTime
    (default `build_time()`: SOURCE_DATE_EPOCH, else the time of the git commit HEAD).
    """
    dest = Path(dest) if dest is not None else default_dest(version)
    available = specs()
    if only:
        known = {s.model for s in available}
        unknown = [m for m in only if m not in known]
        if unknown:
            every = {s.model for s in specs(include_missing=True)}
            missing = [m for m in unknown if m in every]
            raise ValueError(f"no native FMU for {', '.join(unknown)}"
                             + (f" (C core missing in controller_fmu/c/: {', '.join(missing)})" if missing else "")
                             + f"; available: {', '.join(sorted(known))}")
        available = [s for s in available if s.model in only]
    stamp = stamp or build_time()
    targets = version.platforms()
    return _each_model(lambda s: build_one(s, dest, version, stamp, targets), available)


def _each_model(build, specs_: list) -> list[Path]:
    """build(spec) of every model, one compiler process per core (each model in its own temporary folder, the
    FMUs independent of the order); the paths in the order of `specs_`, the first failure raised."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=max(1, min(len(specs_), os.cpu_count() or 1))) as pool:
        return list(pool.map(build, specs_))


def native_models() -> list[str]:
    """The models with a native flavour (a C core for every law of LAWS that has one)."""
    return [s.model for s in specs()]


def missing_cores() -> list[str]:
    """Laws of usmforce.controllers.LAWS without a C core in controller_fmu/c/ (no native FMU:
    e.g. a user's own law from `usmforce new-controller`, until its <law>.[ch] is written)."""
    have = set(native_models())
    return [s.model for s in specs(include_missing=True) if s.model not in have]


def write_headers(where: Path, only: Optional[list[str]] = None) -> list[Path]:
    """Write every model's `<MODEL>_params.h` into `where` (for compiling a core on its own)."""
    where.mkdir(parents=True, exist_ok=True)
    out = []
    for s in specs(include_missing=True):
        if only and s.model not in only:
            continue
        path = where / f"{s.model}_params.h"
        path.write_text(params_header(s.model, s.variables))
        out.append(path)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m usmforce.builder.native", description=__doc__.splitlines()[0])
    ap.add_argument("--fmi", choices=sorted(VERSIONS), default="2", help="the FMI version (default 2)")
    ap.add_argument("--dest", type=Path, default=None, help="output folder (default ./fmus/native, ./fmus/fmi3)")
    ap.add_argument("--only", nargs="+", metavar="MODEL", help="build only these models")
    ap.add_argument("--headers", type=Path, metavar="DIR", help="only write the <MODEL>_params.h headers into DIR")
    ap.add_argument("--list", action="store_true", help="list the models with and without a native flavour")
    args = ap.parse_args(argv)
    if args.list:
        print("native:", " ".join(native_models()))
        print("no C core:", " ".join(missing_cores()) or "-")
        return 0
    if args.headers:
        for p in write_headers(args.headers, args.only):
            print(p)
        return 0
    version = VERSIONS[args.fmi]
    try:
        for p in build(version, args.dest, args.only):
            print(f"{p} ({p.stat().st_size} bytes)")
        for line in version.missing():
            print(line)
    except (ValueError, RuntimeError) as exc:
        print(f"native build: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
