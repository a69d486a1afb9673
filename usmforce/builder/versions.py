"""What differs between the FMI versions the native build makes, one record per version.

The build (usmforce.builder.native) takes an `FmiVersion` as its one parameter: the C layer and the
standard's headers it ships, the function prefix, the workspace folder the FMUs go to, the name of each
platform's binaries folder, the modelDescription writer and the extra files of sources/. Everything else
(the model's C, the compiler flags, the zip) is the same for every version. Adding a version is adding a
record here (and its C layer in fmu_runtime/c/).

The platforms: a `Target` is a machine the build compiles for (its compiler, flags and library suffix);
each version names the targets it has a binaries folder for.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from typing import Callable, Optional

from usmforce.builder import description
from usmforce.errors import UsmforceError

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra")
LDFLAGS = ("-shared", "-s", "-Wl,-z,defs", "-lm")
# windows (mingw-w64): no -fPIC (PE code is relocated by the loader); libgcc linked in, every symbol
# resolved at link time; reproducible: no time stamp in the PE header and the fixed default image
# base (ld's automatic one is a hash of the output path, a temporary folder here)
WIN64_CFLAGS = tuple(f for f in CFLAGS if f != "-fPIC")
WIN64_LDFLAGS = ("-shared", "-s", "-static-libgcc", "-Wl,--no-undefined", "-Wl,--no-insert-timestamp",
                 "-Wl,--disable-auto-image-base")


@dataclass(frozen=True)
class Target:
    """A machine the build compiles for. `cc`: the compiler ($<env>, else `program` on PATH; the host's:
    $CC, else gcc, else cc); `apt`: the Debian packages of a cross compiler (the note when it is missing)."""
    key: str
    cflags: tuple
    ldflags: tuple
    suffix: str
    program: Optional[str] = None   # None: the host's C compiler
    env: Optional[str] = None
    apt: str = ""

    def compiler(self) -> Optional[str]:
        return find_compiler(self)


def find_compiler(target: Target) -> Optional[str]:
    """The compiler of `target` on this machine, None if there is none (the one place tests replace to
    build as on a machine without a cross compiler)."""
    if target.program is None:
        return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    return os.environ.get(target.env) or shutil.which(target.program)


HOST = Target("x86_64-linux", CFLAGS, LDFLAGS, ".so")
AARCH64 = Target("aarch64-linux", CFLAGS, LDFLAGS, ".so", "aarch64-linux-gnu-gcc", "USMF_AARCH64_CC",
                 "gcc-aarch64-linux-gnu libc6-dev-arm64-cross")
WIN64 = Target("x86_64-windows", WIN64_CFLAGS, WIN64_LDFLAGS, ".dll", "x86_64-w64-mingw32-gcc", "USMF_WIN64_CC",
               "gcc-mingw-w64-x86-64")
TARGETS = (HOST, AARCH64, WIN64)


@dataclass(frozen=True)
class Platform:
    """One platform of one FMI version the build makes a binary for: binaries/<name>/<MODEL><suffix>."""
    name: str
    cc: str
    cflags: tuple
    ldflags: tuple
    suffix: str


@dataclass(frozen=True)
class FmiVersion:
    """One FMI version of the native FMUs."""
    version: str             # fmiVersion, "2.0"
    prefix: str              # the C functions' prefix ("fmi2": fmi2DoStep; FMI2_FUNCTION_PREFIX) and the
                             # folder of the standard's headers, fmu_runtime/c/<prefix>/
    layer: str               # the C layer in fmu_runtime/c/, e.g. usmf_fmi2.c
    headers: tuple           # the standard's headers in fmu_runtime/c/<prefix>/
    licence: tuple           # (file in the headers' folder, name in sources/): their licence, when a file of its own
    folder: str              # the workspace's folder of these FMUs: fmus/<folder>/ (and ssp/<folder>/)
    binaries: dict           # Target.key -> the name of its binaries/ folder, in build order (the host first)
    describe: Callable       # (Interface, sources, stamp, guid) -> modelDescription.xml
    build_description: Optional[Callable] = None   # (model, sources) -> sources/buildDescription.xml

    def platforms(self) -> list[Platform]:
        """The platforms this machine builds binaries for: the host's (a C compiler is needed), then each
        cross compiler that is there."""
        out = []
        for target in TARGETS:
            if target.key not in self.binaries:
                continue
            cc = target.compiler()
            if cc is None and target is HOST:
                raise UsmforceError("no C compiler: set CC or install gcc")
            if cc:
                out.append(Platform(self.binaries[target.key], cc, target.cflags, target.ldflags, target.suffix))
        return out

    def missing(self) -> list[str]:
        """One line per platform of this version whose cross compiler is missing (its binaries not built)."""
        return [f"{self.binaries[t.key]} binaries not built: {t.program} not found (Debian: apt-get install "
                f"{t.apt}; or set {t.env})" for t in TARGETS
                if t.key in self.binaries and t is not HOST and t.compiler() is None]


FMI2 = FmiVersion(
    "2.0", "fmi2", "usmf_fmi2.c", ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    ("LICENSE.txt", "fmi2_LICENSE.txt"), "native",
    {HOST.key: "linux64", WIN64.key: "win64"},   # FMI 2.0 names no aarch64 platform
    description.fmi2)
# the FMI 3.0 headers carry their BSD 2-clause licence in each file; FMI 3.0 ships sources with their
# build description
FMI3 = FmiVersion(
    "3.0", "fmi3", "usmf_fmi3.c", ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
    (), "fmi3",
    {HOST.key: "x86_64-linux", AARCH64.key: "aarch64-linux", WIN64.key: "x86_64-windows"},
    description.fmi3, description.build_description)
VERSIONS = {"2": FMI2, "3": FMI3}
