"""The native (C99) flavour of the FMUs: the build (the generated C is usmforce.tools.native_sources).

Every native FMU is generated from the SAME variable tables as its pythonfmu twin
(`usmforce.plant.stage.VARIABLES`, `usmforce.plant.reference.VARIABLES`, each law module's
`VARIABLES` in `usmforce.controllers.LAWS`): names, value references (the table index), units,
start values, descriptions and the range checks are written out here, never kept twice. The
modelDescription is the one the pythonfmu slave class writes (`TableSlave.to_xml`: units,
InitialUnknowns, output dependencies), with the native capabilities and the source files.

Per model this writes into the FMU's `sources/` (flat: every file the model needs)
- `<MODEL>_params.h`: the struct of the model's parameters (`params_header`);
- `usmf_id.h`: the model identifier, the prefix of every external name (`id_header`);
- `<MODEL>_model.c`: the variable table (value reference, start, bounds, check texts), the
  parameter loader and the binding of the model core to the shared FMI layer (`model_source`);
- the shared FMI layer and helpers (fmu_runtime/c/), the FMI 2.0 headers, the model core
  (plant_fmu/c/ or controller_fmu/c/);
then compiles `sources/*.c` (gcc -std=c99 -O2 -fPIC -ffp-contract=off, no -ffast-math; one object
per file) into `binaries/linux64/<MODEL>.so`, and, when the
mingw-w64 cross compiler x86_64-w64-mingw32-gcc is there, into `binaries/win64/<MODEL>.dll` (the
same flags less -fPIC, linked against KERNEL32.dll and msvcrt.dll only, no PE time stamp), and zips
`<dest>/<MODEL>.fmu`, reproducibly (entries sorted, modelDescription.xml first, dates 1980-01-01,
GUID from the content). See docs/native.md.

`build_fmi3` makes the same models as FMI 3.0 co-simulation FMUs (default ./fmus/fmi3): the same
sources with the FMI 3.0 layer usmf_fmi3.c, the FMI 3.0 modelDescription and
sources/buildDescription.xml, binaries/x86_64-linux and, when their cross compilers are there,
binaries/aarch64-linux (aarch64-linux-gnu-gcc) and binaries/x86_64-windows (mingw-w64).

    python -m usmforce.tools.native_build [--dest DIR] [--only MODEL ...] [--headers DIR]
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
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from usmforce.errors import UsmforceError
from usmforce.files import atomic_write_bytes
from usmforce.tools.reproducible import ZIP_DATE, build_time, content_guid
from usmforce.tools.native_sources import (FMI2, FMI3, GUID_PLACEHOLDER, RUNTIME_FILES, FmiLayer, NativeSpec,
                                           build_description, id_header, model_description, model_description_fmi3,
                                           model_source, params_header, runtime_dir, specs)

CFLAGS = ["-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra"]
LDFLAGS = ["-shared", "-s", "-Wl,-z,defs", "-lm"]
# win64 (mingw-w64): no -fPIC (PE code is relocated by the loader); libgcc linked in, every symbol
# resolved at link time; reproducible: no time stamp in the PE header and the fixed default image
# base (ld's automatic one is a hash of the output path, a temporary folder here)
WIN64_CC = "x86_64-w64-mingw32-gcc"
WIN64_CFLAGS = [f for f in CFLAGS if f != "-fPIC"]
WIN64_LDFLAGS = ["-shared", "-s", "-static-libgcc", "-Wl,--no-undefined", "-Wl,--no-insert-timestamp",
                 "-Wl,--disable-auto-image-base"]


@dataclass(frozen=True)
class Platform:
    """One FMI platform the build makes a binary for: binaries/<name>/<MODEL><suffix>."""
    name: str
    cc: str
    cflags: tuple
    ldflags: tuple
    suffix: str


# ---- staging, compiling, zipping ----------------------------------------------------------------
def compiler() -> str | None:
    """The C compiler the build uses: $CC, else gcc, else cc; None if there is none."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def win64_compiler() -> str | None:
    """The mingw-w64 cross compiler for binaries/win64: $USMF_WIN64_CC, else x86_64-w64-mingw32-gcc
    on PATH; None if there is none (the FMUs then carry binaries/linux64 only)."""
    return os.environ.get("USMF_WIN64_CC") or shutil.which(WIN64_CC)


def platforms() -> list[Platform]:
    """The platforms this machine builds binaries for: linux64 (the C compiler), then win64 if the
    cross compiler is there."""
    cc = compiler()
    if not cc:
        raise UsmforceError("no C compiler: set CC or install gcc")
    out = [Platform("linux64", cc, tuple(CFLAGS), tuple(LDFLAGS), ".so")]
    win = win64_compiler()
    if win:
        out.append(Platform("win64", win, tuple(WIN64_CFLAGS), tuple(WIN64_LDFLAGS), ".dll"))
    return out


WIN64_MISSING = (f"win64 binaries not built: {WIN64_CC} not found (Debian: apt-get install gcc-mingw-w64-x86-64; "
                 "or set USMF_WIN64_CC); the native FMUs carry binaries/linux64 only")


def stage_sources(spec: NativeSpec, where: Path, guid: str, layer: FmiLayer = FMI2) -> list[str]:
    """Write every C file the model needs for the FMI version of `layer` into `where` (flat); return
    their names, sorted."""
    where.mkdir(parents=True, exist_ok=True)
    rdir = runtime_dir()
    for name in RUNTIME_FILES + (layer.source,):
        shutil.copyfile(rdir / name, where / name)
    for name in layer.headers:
        shutil.copyfile(rdir / layer.folder / name, where / name)
    if layer.licence:
        shutil.copyfile(rdir / layer.folder / layer.licence[0], where / layer.licence[1])
    for name in spec.core_files:
        shutil.copyfile(spec.core_dir / name, where / name)
    (where / "usmf_id.h").write_text(id_header(spec.model))
    (where / f"{spec.model}_params.h").write_text(params_header(spec.model, spec.variables))
    (where / f"{spec.model}_model.c").write_text(model_source(spec, guid))
    return sorted(p.name for p in where.iterdir())


def compile_model(sources: Path, out: Path, model: str, platform: Optional[Platform] = None) -> None:
    """<cc> <platform's flags> -c sources/<each>.c, then link into `out` (default platform: linux64).

    No object is shared between models: each model's objects carry its own external names
    (usmf_id.h, fmu_runtime/c/usmf_ns.h).
    """
    platform = platform or platforms()[0]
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


def build_one(spec: NativeSpec, dest: Path, stamp: Optional[str] = None) -> Path:
    """The FMI 2.0 native FMU of `spec` into dest/<MODEL>.fmu."""
    return _build_fmu(spec, dest, stamp, FMI2, platforms())


def _build_fmu(spec: NativeSpec, dest: Path, stamp: Optional[str], layer: FmiLayer, targets: list[Platform]) -> Path:
    """Stage the sources of `layer`'s FMI version, describe, compile for `targets`, zip reproducibly."""
    stamp = stamp or build_time()
    describe = model_description if layer is FMI2 else model_description_fmi3
    with tempfile.TemporaryDirectory(prefix=f"usmforce_native_{spec.model}_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        def stage(guid: str) -> list[str]:
            names = stage_sources(spec, src, guid, layer)
            if layer is FMI3:   # FMI 3.0 ships sources with their build description
                (src / "buildDescription.xml").write_bytes(build_description(spec, names))
                names = sorted(names + ["buildDescription.xml"])
            return names

        # the GUID: from the sources and the modelDescription, both with the placeholder GUID
        names = stage(GUID_PLACEHOLDER)
        md = describe(spec, names, stamp)
        guid = content_guid([("modelDescription.xml", md)] + [(f"sources/{n}", (src / n).read_bytes()) for n in names])
        shutil.rmtree(src)
        names = stage(guid)
        md = describe(spec, names, stamp, guid)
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


def default_dest() -> Path:
    """fmus/native/ of the workspace (usmforce.paths.workspace(): the current directory), beside the
    pythonfmu build's fmus/."""
    try:
        from usmforce import paths
        return paths.workspace() / "fmus" / "native"
    except (ImportError, AttributeError):
        return Path.cwd() / "fmus" / "native"


def build_native(dest: Optional[Path] = None, only: Optional[list[str]] = None, *,
                 stamp: Optional[str] = None) -> list[Path]:
    """Build the native FMUs into `dest` (default ./fmus/native); `only`: these model names.

    Models: USMPlant, ForceReference and every law of usmforce.controllers.LAWS whose C core is in
    controller_fmu/c/. Returns the FMU paths in build order. `stamp`: the generationDateAndTime
    (default `build_time()`: SOURCE_DATE_EPOCH, else the time of the git commit HEAD).
    """
    dest = Path(dest) if dest is not None else default_dest()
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
    return _each_model(lambda s: build_one(s, dest, stamp), available)


def _each_model(build, specs_: list) -> list[Path]:
    """build(spec) of every model, one compiler process per core (each model in its own temporary folder, the
    FMUs independent of the order); the paths in the order of `specs_`, the first failure raised."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=max(1, min(len(specs_), os.cpu_count() or 1))) as pool:
        return list(pool.map(build, specs_))


# ---- FMI 3.0: the same models, the same sources but the FMI 3.0 layer, FMI 3.0's platform names ------
AARCH64_CC = "aarch64-linux-gnu-gcc"


def aarch64_compiler() -> str | None:
    """The cross compiler for binaries/aarch64-linux: $USMF_AARCH64_CC, else aarch64-linux-gnu-gcc on
    PATH; None if there is none."""
    return os.environ.get("USMF_AARCH64_CC") or shutil.which(AARCH64_CC)


AARCH64_MISSING = (f"aarch64-linux binaries not built: {AARCH64_CC} not found (Debian: apt-get install "
                   "gcc-aarch64-linux-gnu libc6-dev-arm64-cross; or set USMF_AARCH64_CC)")
WIN64_MISSING_FMI3 = (f"x86_64-windows binaries not built: {WIN64_CC} not found (Debian: apt-get install "
                      "gcc-mingw-w64-x86-64; or set USMF_WIN64_CC)")


def platforms_fmi3() -> list[Platform]:
    """FMI 3.0's platforms this machine builds: x86_64-linux (the C compiler, with the linux64 flags),
    aarch64-linux and x86_64-windows when their cross compilers are there (the same flags as
    linux64 and win64: -ffp-contract=off matters most on aarch64, where gcc fuses a*b+c by default)."""
    linux, *rest = platforms()
    out = [Platform("x86_64-linux", linux.cc, linux.cflags, linux.ldflags, linux.suffix)]
    arm = aarch64_compiler()
    if arm:
        out.append(Platform("aarch64-linux", arm, linux.cflags, linux.ldflags, linux.suffix))
    out += [Platform("x86_64-windows", p.cc, p.cflags, p.ldflags, p.suffix) for p in rest if p.name == "win64"]
    return out


def fmi3_missing() -> list[str]:
    """One line per FMI 3.0 platform whose cross compiler is missing (its binaries are not built)."""
    return ([] if aarch64_compiler() else [AARCH64_MISSING]) + ([] if win64_compiler() else [WIN64_MISSING_FMI3])


def default_dest_fmi3() -> Path:
    """fmus/fmi3/ of the workspace, beside fmus/native/."""
    return default_dest().parent / "fmi3"


def build_fmi3(dest: Optional[Path] = None, only: Optional[list[str]] = None, *,
               stamp: Optional[str] = None) -> list[Path]:
    """Build the FMI 3.0 co-simulation FMUs of the native models into `dest` (default ./fmus/fmi3):
    the FMI 2.0 native FMUs' models, C sources and variable tables with the FMI 3.0 layer
    (usmf_fmi3.c), binaries for platforms_fmi3(), sources/buildDescription.xml. Returns the paths."""
    dest = Path(dest) if dest is not None else default_dest_fmi3()
    picked = [s for s in specs() if not only or s.model in only]
    unknown = sorted(set(only or ()) - {s.model for s in picked})
    if unknown:
        raise ValueError(f"no native model {', '.join(unknown)}; available: {', '.join(native_models())}")
    stamp = stamp or build_time()
    targets = platforms_fmi3()
    return _each_model(lambda s: _build_fmu(s, dest, stamp, FMI3, targets), picked)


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
    ap = argparse.ArgumentParser(prog="python -m usmforce.tools.native_build", description=__doc__.splitlines()[0])
    ap.add_argument("--dest", type=Path, default=None, help="output folder (default ./fmus/native)")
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
    try:
        for p in build_native(args.dest, args.only):
            print(f"{p} ({p.stat().st_size} bytes)")
        if not win64_compiler():
            print(WIN64_MISSING)
    except (ValueError, RuntimeError) as exc:
        print(f"native_build: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
