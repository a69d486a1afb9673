"""A built FMU driven by a native C FMI 2.0 host (tests/native/fmi_host.c), no Python host process.

What this shows, and how (see docs/other-tools.md, "Non-Python FMI hosts on Linux"):
- the pythonfmu binary cannot even be dlopen()ed by a process without libpython: it has a
  data relocation (GLOB_DAT) against `_Py_NoneStruct`, resolved at load time whatever the
  RTLD_LAZY/RTLD_NOW flag, so nothing inside the FMU gets a chance to load libpython itself;
- a host that loads libpython first works, either with LD_PRELOAD or by dlopen(libpython,
  RTLD_NOW | RTLD_GLOBAL) itself before the FMU (no LD_PRELOAD needed); the only other
  environment variable it needs is PYTHONHOME (the prefix of the Python that libpython belongs
  to), which these tests pass in an otherwise EMPTY environment;
- the native host's outputs equal FMPy's bit for bit (same Python code, same arithmetic);
- the FMUs' shipped code imports only the standard library and modules shipped inside the FMU.
"""
from __future__ import annotations

import ast
import math
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np
import pytest
from fmpy import read_model_description

from conftest import FMU_DIR, SSP_DIR, fmu_path, run_fmu
from usmforce.plant import stage
from usmforce.fmi.fmu import safe_extract
from usmforce.runtime.interface import by_name

HOST_SRC = Path(__file__).resolve().parent.parent / "native" / "fmi_host.c"
H = 1e-3
OUTPUTS = ("x", "f", "x_true", "v_true", "f_true")


# ---- fixtures ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found on PATH: the native FMI host (tests/native/fmi_host.c) cannot be compiled")
    exe = tmp_path_factory.mktemp("native") / "fmi_host"
    proc = subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-o", str(exe),
                           str(HOST_SRC), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling {HOST_SRC.name} failed:\n{proc.stderr}"
    return exe


@pytest.fixture(scope="module")
def libpython() -> Path:
    """The shared libpython of the Python running the tests (sysconfig LIBDIR/LDLIBRARY)."""
    libdir, ldlib = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    soname = sysconfig.get_config_var("INSTSONAME")
    for name in (ldlib, soname):
        if libdir and name and (name.endswith(".so") or ".so." in name):  # not a static libpython*.a
            path = Path(libdir) / name
            if path.is_file():
                return path
    pytest.skip(f"this Python ({sys.executable}) has no shared libpython (LIBDIR={libdir}, LDLIBRARY={ldlib}); "
                "a non-Python host needs one")


def python_home() -> str:
    """PYTHONHOME for an embedded interpreter of this Python: its (base) installation prefix."""
    if sys.base_prefix == sys.base_exec_prefix:
        return sys.base_prefix
    return f"{sys.base_prefix}:{sys.base_exec_prefix}"


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """USMPlant.fmu unzipped (by Python; the C host gets a folder), and its model description."""
    where = safe_extract(fmu_path("USMPlant"), tmp_path_factory.mktemp("USMPlant_unzipped"))
    md = read_model_description(str(where / "modelDescription.xml"))
    return where, md


# ---- helpers ---------------------------------------------------------------------------------------
def host_args(host: Path, plant, params: dict, u_file: Path | None, steps: int,
              u_const: float = 0.0, libpython: Path | None = None, local: bool = False) -> list[str]:
    where, md = plant
    vr = {v.name: v for v in md.modelVariables}
    args = [str(host), "--so", str(where / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"),
            "--resources", (where / "resources").as_uri(), "--guid", md.guid,
            "--steps", str(steps), "--h", repr(H)]
    if libpython is not None:
        args += ["--libpython-local" if local else "--libpython", str(libpython)]
    for name, value in params.items():
        v = vr[name]
        if v.type == "Integer":
            args += ["--int", f"{v.valueReference}={int(value)}"]
        else:
            args += ["--real", f"{v.valueReference}={float(value)!r}"]
    u = vr["u"].valueReference
    args += ["--input", f"{u}@{u_file}" if u_file else f"{u}={u_const!r}"]
    args += ["--out", ",".join(f"{n}={vr[n].valueReference}" for n in OUTPUTS)]
    return args


def run_host(args, env) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)


def parse_csv(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.strip().splitlines()
    header = lines[0].split(",")
    rows = [[float(x) for x in line.split(",")] for line in lines[1:]]  # %.17g round-trips exactly
    return header, np.array(rows)


# ---- the finding: the binary needs libpython at load time -------------------------------------------
def test_fmu_binary_cannot_be_loaded_without_libpython(host, plant):
    proc = run_host(host_args(host, plant, {}, None, 1), env={})
    assert proc.returncode == 3, proc.stderr
    assert "dlopen" in proc.stderr and "undefined symbol: _Py" in proc.stderr, proc.stderr


def test_libpython_loaded_rtld_local_does_not_help(host, plant, libpython):
    """The Py* symbols must be in the global scope: dlopen(libpython, RTLD_LOCAL) first is not enough."""
    proc = run_host(host_args(host, plant, {}, None, 1, libpython=libpython, local=True),
                    env={"PYTHONHOME": python_home()})
    assert proc.returncode == 3, proc.stderr
    assert "undefined symbol: _Py" in proc.stderr, proc.stderr


# ---- native host == FMPy, bit for bit ---------------------------------------------------------------
# Nominal plant with every effect on (friction, hysteresis, disturbance, noise, quantisation), a
# few parameters changed so that start values are seen to pass through, and a scripted drive
# that presses into the membrane, oscillates and retracts.
PARAMS = {"seed": 11, "f_noise": 2e-3, "c": 5.5, "x0": stage.X0_PRELOAD + 1e-5, "adc_bits": 14,
          "x_min": -0.1, "x_max": 0.1}  # the retraction goes beyond the 19 mm travel, on purpose
STEPS = 1500


def drive(k: int) -> float:
    t = k * H
    return 0.55 + 0.4 * math.sin(2 * math.pi * 2.0 * t) + (0.8 if 0.3 <= t < 0.6 else 0.0) - (3.0 if t >= 1.2 else 0.0)


@pytest.fixture(scope="module")
def fmpy_reference():
    U = [drive(k) for k in range(STEPS)]
    t, Y = run_fmu("USMPlant", PARAMS, STEPS * H, h=H, inputs={"u": lambda t: U[int(round(t / H))]},
                   outputs=OUTPUTS, name="native")
    return U, t, Y


@pytest.mark.parametrize("how", ["LD_PRELOAD", "dlopen RTLD_GLOBAL"])
def test_native_host_outputs_equal_fmpy_bitwise(host, plant, libpython, fmpy_reference, tmp_path, how):
    U, t_ref, Y_ref = fmpy_reference
    u_file = tmp_path / "u.txt"
    u_file.write_text("".join(f"{u!r}\n" for u in U))
    env = {"PYTHONHOME": python_home()}  # nothing else: no PATH, no PYTHONPATH, no LD_LIBRARY_PATH
    if how == "LD_PRELOAD":
        env["LD_PRELOAD"] = str(libpython)
        args = host_args(host, plant, PARAMS, u_file, STEPS)
    else:
        args = host_args(host, plant, PARAMS, u_file, STEPS, libpython=libpython)
    proc = run_host(args, env)
    assert proc.returncode == 0, f"native host failed (exit {proc.returncode}):\n{proc.stderr}"
    header, data = parse_csv(proc.stdout)
    assert header == ["t", *OUTPUTS]
    assert data.shape == (STEPS + 1, 1 + len(OUTPUTS))
    assert np.array_equal(data[:, 0], np.arange(STEPS + 1) * H)
    # the scenario is not trivial: contact force moves, noise is present, stage retracts at the end
    f_true = Y_ref[:, 4]
    assert f_true.max() > 0.1 and np.ptp(f_true[:1200]) > 0.05 and f_true[-1] == 0.0
    assert np.any(Y_ref[:, 1] != Y_ref[:, 4])
    # same code, same arithmetic, same interpreter version: identical to the last bit
    Y = data[:, 1:]
    diff = np.argwhere(Y != Y_ref)
    assert diff.size == 0, (f"{len(diff)} values differ, first at row {diff[0][0]} ({OUTPUTS[diff[0][1]]}): "
                            f"native {Y[tuple(diff[0])]!r} vs FMPy {Y_ref[tuple(diff[0])]!r}")


def test_native_host_sees_parameter_error_through_its_logger(host, plant, libpython):
    """m = -1 kg: fmi2SetReal fails (pythonfmu reports fmi2Fatal) and the FMU's reason reaches the
    host's logger callback, worded as the plant's own variable table words it."""
    proc = run_host(host_args(host, plant, {"m": -1.0}, None, 10, libpython=libpython),
                    env={"PYTHONHOME": python_home()})
    assert proc.returncode == 4, proc.stderr
    expected = by_name(stage.VARIABLES)["m"].check(-1.0)
    assert expected in proc.stderr, proc.stderr
    assert "fmi2SetReal(vr 0) returned fmi2Fatal" in proc.stderr, proc.stderr


# ---- what a host's Python must provide: the standard library only -----------------------------------
def _imports(source: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("fmu", sorted(p.stem for p in FMU_DIR.glob("*.fmu")) or ["USMPlant"])
def test_shipped_code_imports_only_stdlib_and_its_own_modules(fmu):
    with zipfile.ZipFile(fmu_path(fmu)) as zf:
        sources = {n: zf.read(n).decode() for n in zf.namelist()
                   if n.startswith("resources/") and n.endswith(".py")}
    shipped = {PurePosixPath(n).parts[1].removesuffix(".py") for n in sources}
    needed = set().union(*(_imports(s) for s in sources.values()))
    foreign = sorted(needed - shipped - set(sys.stdlib_module_names))
    assert not foreign, f"{fmu}.fmu imports modules that are neither shipped nor standard library: {foreign}"
    assert {"pythonfmu", f"_usmf_{fmu}"} <= shipped


# ---- several different FMUs in one native host: the whole loop, and a clean process exit ----------
# pythonfmu 0.7.0's Linux binary used freed memory at process exit (finalizePythonInterpreter, run
# by the library's ELF destructor after the C++ static destructor had freed its PyState); each
# loaded pythonfmu library did it once, and two different FMUs could end the host in glibc's
# "free(): corrupted unsorted chunks". The build reduces that function to a return (usmforce.builder.pythonfmu_flavour).
ORIGINAL_BINARY = Path(__import__("pythonfmu").__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
SYSTEM_STEPS = 300
TABLE2 = {"reference": {"frequency": 1.0}, "controller": {"k_i": 0.0}}
ORDER = ("controller", "reference", "plant")  # the master's Gauss-Seidel order in a plain sequential loop


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """The BCITSMC system of the SSP (its bindings + Table II overrides) as native-host arguments."""
    from usmforce.ssp.read import SspFolder
    from usmforce.cosim.system import component_specs
    with SspFolder(SSP_DIR) as folder:
        specs = {s.name: s for s in component_specs(folder.ssd("BCITSMC"), TABLE2)}
        assert set(specs) == set(ORDER)
        args, columns = [], []
        index = {name: j for j, name in enumerate(ORDER)}
        for name in ORDER:
            spec = specs[name]
            where = safe_extract(spec.fmu, tmp_path_factory.mktemp(f"{name}_unzipped"))
            md = read_model_description(str(where / "modelDescription.xml"))
            vr = {v.name: v for v in md.modelVariables}
            args += ["--so", str(where / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"),
                     "--resources", (where / "resources").as_uri(), "--guid", md.guid, "--instance", name]
            for pname, value in spec.parameters.items():
                v = vr[pname]
                args += (["--int", f"{v.valueReference}={int(value)}"] if v.type == "Integer"
                         else ["--real", f"{v.valueReference}={float(value)!r}"])
            for inp, src, out in spec.inputs:
                args += ["--input", f"{vr[inp].valueReference}<{index[src]}.{out}"]
            args += ["--out", ",".join(f"{o}={vr[o].valueReference}" for o in spec.outputs)]
            columns += [f"{name}.{o}" for o in spec.outputs]
        yield list(specs.values()), args, columns


def test_binary_teardown_fix_is_one_byte_ret(tmp_path, built_fmus):
    """Every FMU's linux64 binary is pythonfmu's own but for one byte: finalizePythonInterpreter
    returns at once (read back with binutils' objdump, not with the build's ELF reader)."""
    objdump = shutil.which("objdump")
    if objdump is None:
        pytest.skip("objdump (binutils) not found")
    original = ORIGINAL_BINARY.read_bytes()
    for fmu in built_fmus.values():
        with zipfile.ZipFile(fmu) as zf:
            so = zf.read(f"binaries/linux64/{fmu.stem}.so")
        diff = [i for i, (a, b) in enumerate(zip(so, original)) if a != b]
        assert len(so) == len(original) and len(diff) == 1 and so[diff[0]] == 0xC3, fmu.name
        (tmp_path / "x.so").write_bytes(so)
        dis = subprocess.run([objdump, "-d", "--disassemble=finalizePythonInterpreter", str(tmp_path / "x.so")],
                             capture_output=True, text=True, check=True).stdout
        body = dis.split("<finalizePythonInterpreter>:", 1)[1].strip().splitlines()
        assert "endbr64" in body[0] and body[1].split("\t")[-1].strip() == "ret", fmu.name


def test_three_different_fmus_in_a_native_host_equal_the_master_and_exit_cleanly(host, libpython, system):
    """Controller, reference and plant (three different pythonfmu FMUs, one interpreter) in the C
    host: exit status 0 after the results, nothing on stderr, and the loop equals the project's
    Gauss-Seidel master (FMPy) bit for bit."""
    from usmforce.cosim.master import simulate
    specs, args, columns = system
    proc = run_host([str(host), "--steps", str(SYSTEM_STEPS), "--h", repr(H), *args],
                    env={"PYTHONHOME": python_home(), "LD_PRELOAD": str(libpython)})
    assert proc.returncode == 0, f"native host exit {proc.returncode}:\n{proc.stderr[-2000:]}"
    assert proc.stderr == ""
    header, data = parse_csv(proc.stdout)
    assert data.shape == (SYSTEM_STEPS + 1, 1 + len(columns))
    ref = simulate(specs, SYSTEM_STEPS * H, H)
    for j, col in enumerate(columns, start=1):
        mine, theirs = data[:, j], ref.column(col)
        if col == "controller.u":  # the host prints u_k after step k (row k+1); the master stamps it t_k
            mine, theirs = mine[1:], theirs[:-1]
        assert np.array_equal(mine, theirs), col
    assert np.ptp(ref.column("plant.f")) > 0.05  # the loop tracks the 1 Hz S-curve, not a constant


@pytest.mark.platform   # valgrind's memcheck: not in `make check`
def test_different_fmus_in_a_native_host_leave_no_memory_error_at_exit(host, libpython, system):
    """Under valgrind's memcheck: no invalid access anywhere, including the exit handlers (before the
    build's fix: 'Invalid read of size 4 at finalizePythonInterpreter ... inside a block of size 128
    free'd', once per pythonfmu library)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind not found (Debian: apt-get install valgrind)")
    _, args, _ = system
    proc = run_host([valgrind, "--error-exitcode=99", str(host), "--steps", "3", "--h", repr(H), *args],
                    env={"PYTHONHOME": python_home(), "LD_PRELOAD": str(libpython)})
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr and "finalizePythonInterpreter" not in proc.stderr
