"""The native FMUs on aarch64 Linux, both FMI versions (issue 24 item 3; docs/native.md "Across platforms"), under
qemu-user against glibc's aarch64 libm: the 10 s paper loop of every law in both master orders gives the linux64
reference rows of the shipped FMI 2.0 binaries on this machine (conftest.linux64_paper_loop), bit for bit, every
row:
- FMI 2.0: an FMI 2.0 FMU has no aarch64 platform folder (the standard names win32/64, linux32/64, darwin32/64
  only), so every model's shipped `sources/` is compiled here by Debian's cross compiler with the build's own
  flags and link line (usmforce.builder.native.compile_model), as a tool on such a machine builds it, and run in
  tests/native/fmi_host.c built likewise;
- FMI 3.0: the FMUs ship binaries/aarch64-linux (fmus/fmi3), run in tests/native/fmi3_host.c built likewise.

Needs gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user-static (Debian); without them the test skips
and says which is missing, and fails instead when USMF_REQUIRE_AARCH64=1 (.ci/run). Marked `platform`: the
emulator and the cross build are not in `make check`.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from conftest import (MODES, compile_host, first_difference, laws, made_once, paper_loop3_args, paper_loop_args,
                      run_host)

pytestmark = pytest.mark.platform

CROSS_CC = "aarch64-linux-gnu-gcc"
QEMU = "qemu-aarch64-static"
SYSROOT = Path("/usr/aarch64-linux-gnu")   # libc6-dev-arm64-cross: the target's libc, libm, ld.so


@pytest.fixture(scope="session")
def aarch64(tmp_path_factory, linux64_paper_loop):
    """(qemu command, binary(model): the sources/ of the model's FMI 2.0 native FMU (linux64_paper_loop's unzipped
    folder) cross-compiled into <model>.so, hosts {"fmi2": fmi_host, "fmi3": fmi3_host} cross-compiled), each made
    once in the session (conftest.made_once)."""
    missing = [f"{tool} ({package})" for tool, package in ((CROSS_CC, "gcc-aarch64-linux-gnu"), (QEMU, "qemu-user-static"))
               if shutil.which(tool) is None]
    if not (SYSROOT / "lib" / "libm.so.6").is_file():
        missing.append(f"{SYSROOT}/lib/libm.so.6 (libc6-dev-arm64-cross)")
    if missing:
        reason = f"not installed: {', '.join(missing)}"
        if os.environ.get("USMF_REQUIRE_AARCH64") == "1":
            pytest.fail(reason + "; USMF_REQUIRE_AARCH64=1")
        pytest.skip(reason)
    from usmforce.builder.native import CFLAGS, LDFLAGS, Platform, compile_model
    platform = Platform("aarch64", CROSS_CC, tuple(CFLAGS), tuple(LDFLAGS), ".so")

    def build(so: Path, model: str) -> None:
        compile_model(linux64_paper_loop.dirs[model] / "sources", so, model, platform)   # objects: beside sources/
        elf = so.read_bytes()[:20]
        assert elf[:4] == b"\x7fELF" and int.from_bytes(elf[18:20], "little") == 183, model   # EM_AARCH64

    def binary(model: str) -> Path:
        return made_once(tmp_path_factory, f"aarch64-fmi2-{model}.so", lambda so: build(so, model))

    hosts = {version: made_once(tmp_path_factory, f"{source}-aarch64",
                                lambda exe, source=source: compile_host(CROSS_CC, source, exe))
             for version, source in (("fmi2", "fmi_host"), ("fmi3", "fmi3_host"))}
    return [QEMU, "-L", str(SYSROOT)], binary, hosts


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_the_paper_loop_on_aarch64_equals_linux64_bit_for_bit_in_both_fmi_versions(aarch64, law, mode,
                                                                                   linux64_paper_loop, tmp_path):
    qemu, binary, hosts = aarch64
    linux = linux64_paper_loop.rows(law, mode)
    # FMI 2.0: fmi_host's arguments with the cross-compiled binaries in place of the shipped linux64 ones
    args = paper_loop_args(law, linux64_paper_loop.dirs, mode)
    cross = {str(linux64_paper_loop.dirs[m] / "binaries" / "linux64" / f"{m}.so"): str(binary(m))
             for m in (law, "USMPlant", "ForceReference")}
    arm_args = [cross.get(a, a) for a in args]
    assert sum(a in cross.values() for a in arm_args) == 3
    fmi2 = run_host([*qemu, str(hosts["fmi2"]), *arm_args], tmp_path / "fmi2-aarch64.csv")
    differs = first_difference(f"{law} {mode}: FMI 2.0 on aarch64 against linux64", linux, fmi2)
    assert differs is None, differs
    # FMI 3.0: the shipped aarch64-linux binaries
    args3 = paper_loop3_args(law, linux64_paper_loop.fmi3_dirs(), mode, "aarch64-linux")
    fmi3 = run_host([*qemu, str(hosts["fmi3"]), *args3], tmp_path / "fmi3-aarch64.csv")
    differs = first_difference(f"{law} {mode}: FMI 3.0 on aarch64 against FMI 2.0 on linux64", linux, fmi3,
                               skip_header=True)
    assert differs is None, differs
