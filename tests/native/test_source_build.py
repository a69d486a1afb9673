"""A tool on a platform without a shipped binary compiles the FMU's `sources/` (docs/other-tools.md), one test per
FMI version: FMPy's builder (fmpy.build.build_platform_binary: CMake over the FMI 2.0 modelDescription's
<SourceFiles>, over FMI 3.0's sources/buildDescription.xml) replaces the plant's deleted binary of this platform,
and the paper loop with the other shipped FMUs in the C host gives the linux64 reference rows
(conftest.linux64_paper_loop), bit for bit (same compiler, same libm; gcc emits no FMA for x86-64 by default, so
-ffp-contract=off, which FMPy's builder does not pass, changes nothing here: docs/native.md "Across platforms")."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from conftest import compile_host, first_difference, paper_loop3_args, paper_loop_args, run_host

# FMPy 0.3.32's CMake project links no libm: its binary loads only into a process that has libm already (Python,
# and the host here, linked with -lm kept)
HOST_LIBS = ("-ldl", "-Wl,--no-as-needed", "-lm")


@pytest.mark.parametrize("version,host,platform", [("native", "fmi_host", "linux64"),
                                                   ("fmi3", "fmi3_host", "x86_64-linux")], ids=["fmi2", "fmi3"])
def test_fmpy_builds_the_deleted_binary_from_sources_and_the_paper_loop_gives_the_reference_rows(
        version, host, platform, linux64_paper_loop, tmp_path):
    gcc = shutil.which("gcc")
    if shutil.which("cmake") is None or gcc is None:
        pytest.skip("cmake and gcc are needed by fmpy.build")
    from fmpy.build import build_platform_binary
    dirs = dict(linux64_paper_loop.dirs if version == "native" else linux64_paper_loop.fmi3_dirs())
    plant = dirs["USMPlant"] = Path(shutil.copytree(dirs["USMPlant"], tmp_path / "USMPlant"))   # the session's build
    binary = plant / "binaries" / platform / "USMPlant.so"
    shipped = binary.read_bytes()
    shutil.rmtree(plant / "binaries")
    build_platform_binary(str(plant.resolve()))   # an absolute path, as FMPy needs
    assert sorted(p.name for p in (plant / "binaries").iterdir()) == [platform]
    assert binary.read_bytes() != shipped          # really rebuilt (other flags: not the same file)
    exe = compile_host(gcc, host, tmp_path / host, HOST_LIBS)
    args = (paper_loop_args if version == "native" else paper_loop3_args)("BCITSMC", dirs, "gauss-seidel")
    rows = run_host([str(exe), *args], tmp_path / "rows.csv")
    differs = first_difference(f"{version}: the plant rebuilt by fmpy", linux64_paper_loop.rows("BCITSMC", "gauss-seidel"),
                               rows, skip_header=version == "fmi3")
    assert differs is None, differs
