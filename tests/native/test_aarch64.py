"""The native FMUs on aarch64 Linux (issue 24 item 3; docs/native.md "Across platforms"): every model's
shipped `sources/` compiled by Debian's cross compiler with the build's own flags and link line
(usmforce.tools.native_build.compile_model), tests/native/fmi_host.c from its one source likewise,
and the 10 s paper loop of every law in both master orders run under qemu-user against glibc's
aarch64 libm, compared with the linux64 run of the shipped binaries on this machine: equal bit for
bit, every row. An FMI 2.0 FMU has no aarch64 platform folder (the standard names win32/64,
linux32/64, darwin32/64 only): the binaries are built here from `sources/`, as a tool on such a
machine builds them; they are not shipped.

Needs gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user-static (Debian); without them the
test skips and says which is missing.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from conftest import FMU_DIR, PAPER_LOOP_STEPS, paper_loop_args, run_host

HERE = Path(__file__).resolve().parent
CROSS_CC = "aarch64-linux-gnu-gcc"
QEMU = "qemu-aarch64-static"
SYSROOT = Path("/usr/aarch64-linux-gnu")   # libc6-dev-arm64-cross: the target's libc, libm, ld.so


def laws():
    """BCITSMC (the paper's law) in the fast tier; the other four in the slow tier (`system`): under
    qemu a 10 s loop takes 2-3 s, the cross build of a model's sources about 5 s."""
    from usmforce.controllers import LAWS
    return [pytest.param(law, marks=() if law == "BCITSMC" else pytest.mark.system) for law in LAWS]


@pytest.fixture(scope="module")
def aarch64(tmp_path_factory):
    """binary(model): the model's native FMU unzipped, its sources cross-compiled (once); the two
    hosts."""
    missing = [t for t in (CROSS_CC, QEMU, "gcc") if shutil.which(t) is None]
    if not (SYSROOT / "lib" / "libm.so.6").is_file():
        missing.append(f"{SYSROOT}/lib/libm.so.6 (libc6-dev-arm64-cross)")
    if missing:
        pytest.skip(f"not installed: {', '.join(missing)} (Debian: gcc-aarch64-linux-gnu libc6-dev-arm64-cross "
                    "qemu-user-static)")
    from usmforce.tools.native_build import CFLAGS, LDFLAGS, Platform, compile_model
    platform = Platform("aarch64", CROSS_CC, tuple(CFLAGS), tuple(LDFLAGS), ".so")
    where = tmp_path_factory.mktemp("aarch64")
    hosts = {}
    for name, cc in (("aarch64", CROSS_CC), ("linux64", "gcc")):
        hosts[name] = where / f"fmi_host_{name}"
        cmd = [cc, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-o", str(hosts[name]),
               str(HERE / "fmi_host.c"), "-ldl", "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, " ".join(cmd) + "\n" + proc.stderr
    built = {}

    def binary(model: str):
        """(unzipped folder, its aarch64 binary binaries/aarch64/<model>.so)"""
        if model not in built:
            with zipfile.ZipFile(FMU_DIR / "native" / f"{model}.fmu") as zf:
                zf.extractall(where / model)
            so = where / model / "binaries" / "aarch64" / f"{model}.so"
            compile_model(where / model / "sources", so, model, platform)
            elf = so.read_bytes()[:20]
            assert elf[:4] == b"\x7fELF" and int.from_bytes(elf[18:20], "little") == 183, model   # EM_AARCH64
            built[model] = (where / model, so)
        return built[model]
    return binary, hosts


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("law", laws())
def test_the_paper_loop_on_aarch64_equals_linux64_bit_for_bit(aarch64, law, mode, tmp_path):
    binary, hosts = aarch64
    models = [law, "USMPlant", "ForceReference"]
    dirs = [binary(m)[0] for m in models]
    args = paper_loop_args(law, dict(zip(models, dirs)), mode)
    linux = run_host([str(hosts["linux64"]), *args], tmp_path / "linux64.csv")
    shipped = {str(d / "binaries" / "linux64" / f"{m}.so"): str(binary(m)[1]) for m, d in zip(models, dirs)}
    arm_args = [shipped.get(a, a) for a in args]
    assert sum(a in shipped.values() for a in arm_args) == 3
    arm = run_host([QEMU, "-L", str(SYSROOT), str(hosts["aarch64"]), *arm_args], tmp_path / "aarch64.csv")
    assert len(linux.splitlines()) == PAPER_LOOP_STEPS + 2
    if arm != linux:
        lines_l, lines_a = linux.splitlines(), arm.splitlines()
        row = next(i for i, (a, b) in enumerate(zip(lines_l, lines_a)) if a != b)
        header = lines_l[0].split(",")
        names = [h for h, x, y in zip(header, lines_l[row].split(","), lines_a[row].split(",")) if x != y]
        pytest.fail(f"{law} {mode}: aarch64 differs from linux64 from row {row - 1} (step {row - 2}), in {names}")
