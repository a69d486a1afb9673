"""The win64 binaries of the native FMUs (issue 24): what the DLLs link against and export, read
from the PE file itself (parsed here, not by a tool of the build), and the build without the
cross compiler; the project's C hosts (fmi_host.c, fmi3_host.c, ssp_host.c) built for win64 from their one
source and run under Wine (the tests marked `platform`): the paper loop of every law in both orders, FMI 2.0
against the linux64 reference rows (conftest.linux64_paper_loop) and FMI 3.0 (x86_64-windows) against FMI 2.0
(win64) in the same run; the paper suite's sample through the SSP host.

The win64 tests need x86_64-w64-mingw32-gcc (Debian: gcc-mingw-w64-x86-64); without it they skip,
unless USMF_REQUIRE_WIN64=1 (set by .ci/run), where a missing compiler is a failure.
"""
from __future__ import annotations

import fcntl
import os
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import (FMU_DIR, MODES, PAPER_LOOP_STEPS, PAPER_SAMPLE_RUNS, ROOT, compile_host, first_difference, laws,
                      made_once, paper_loop3_args, paper_loop_args, paper_suite_ssp_host_runs, session_temp, WHOLE_SUITE)

NATIVE_DIR = FMU_DIR / "native"
FMI2_HEADER = ROOT / "fmu_runtime" / "c" / "fmi2" / "fmi2Functions.h"
SYSTEM_DLLS = {"KERNEL32.dll", "msvcrt.dll"}   # on every Windows since XP; no libgcc, no mingw runtime DLL


def need_win64():
    from usmforce.builder.versions import WIN64
    if WIN64.compiler() is None:
        if os.environ.get("USMF_REQUIRE_WIN64") == "1":
            pytest.fail("USMF_REQUIRE_WIN64=1 but x86_64-w64-mingw32-gcc is not installed")
        pytest.skip("x86_64-w64-mingw32-gcc not found: no win64 binaries are built")


# ---- a PE32+ reader: the import and export tables (Microsoft PE/COFF specification) ---------------
class PE:
    def __init__(self, data: bytes):
        self.data = data
        assert data[:2] == b"MZ", "no DOS header"
        pe = struct.unpack_from("<I", data, 0x3C)[0]
        assert data[pe:pe + 4] == b"PE\0\0", "no PE signature"
        (self.machine, n_sections, self.timestamp, _, _, opt_size,
         self.characteristics) = struct.unpack_from("<HHIIIHH", data, pe + 4)
        opt = pe + 24
        self.magic = struct.unpack_from("<H", data, opt)[0]
        assert self.magic == 0x20B, "not PE32+"
        n_dirs = struct.unpack_from("<I", data, opt + 108)[0]
        self.dirs = [struct.unpack_from("<II", data, opt + 112 + 8 * i) for i in range(n_dirs)]
        self.sections = []
        for i in range(n_sections):
            s = opt + opt_size + 40 * i
            vsize, vaddr, rsize, raddr = struct.unpack_from("<IIII", data, s + 8)
            self.sections.append((vaddr, max(vsize, rsize), raddr))

    def offset(self, rva: int) -> int:
        for vaddr, size, raddr in self.sections:
            if vaddr <= rva < vaddr + size:
                return rva - vaddr + raddr
        raise ValueError(f"RVA {rva:#x} in no section")

    def cstr(self, rva: int) -> str:
        o = self.offset(rva)
        return self.data[o:self.data.index(b"\0", o)].decode("ascii")

    def imported_dlls(self) -> list[str]:
        rva, _ = self.dirs[1]                       # IMAGE_DIRECTORY_ENTRY_IMPORT
        out, o = [], self.offset(rva)
        while True:
            desc = struct.unpack_from("<IIIII", self.data, o)
            if not any(desc):
                return out
            out.append(self.cstr(desc[3]))          # Name
            o += 20

    def exported_names(self) -> list[str]:
        rva, _ = self.dirs[0]                       # IMAGE_DIRECTORY_ENTRY_EXPORT
        o = self.offset(rva)
        n_names = struct.unpack_from("<I", self.data, o + 24)[0]      # NumberOfNames
        names = self.offset(struct.unpack_from("<I", self.data, o + 32)[0])   # AddressOfNames
        return [self.cstr(struct.unpack_from("<I", self.data, names + 4 * i)[0]) for i in range(n_names)]


def fmi2_cosimulation_functions() -> set[str]:
    """The functions an FMI 2.0 co-simulation FMU exports, from the standard header: the common
    ones and those of the Co-Simulation section (not Model Exchange)."""
    text = FMI2_HEADER.read_text()
    defines = text[:text.index("#define fmi2Version")]   # the name macros come first
    common = defines[:defines.index("Functions for FMI2 for Model Exchange")]
    cs = defines[defines.index("Functions for FMI2 for Co-Simulation"):]
    pattern = re.compile(r"^#define (fmi2\w+)\s+fmi2FullName\(\1\)", re.M)
    return set(pattern.findall(common)) | set(pattern.findall(cs))


def native_fmus() -> dict:
    found = {p.stem: p for p in sorted(NATIVE_DIR.glob("*.fmu"))}
    if not found:
        pytest.fail(f"no native FMUs in {NATIVE_DIR}: run `usmforce build` (make test does)")
    return found


def test_the_header_lists_the_34_cosimulation_functions():
    names = fmi2_cosimulation_functions()
    assert len(names) == 34 and {"fmi2Instantiate", "fmi2DoStep", "fmi2GetRealStatus"} <= names
    assert not names & {"fmi2SetTime", "fmi2GetDerivatives"}


def test_every_native_fmu_has_a_win64_dll_that_needs_only_system_dlls_and_exports_fmi2():
    need_win64()
    want = fmi2_cosimulation_functions()
    for model, fmu in native_fmus().items():
        with zipfile.ZipFile(fmu) as zf:
            binaries = sorted(n for n in zf.namelist() if n.startswith("binaries/"))
            assert binaries == [f"binaries/linux64/{model}.so", f"binaries/win64/{model}.dll"], model
            pe = PE(zf.read(f"binaries/win64/{model}.dll"))
        assert pe.machine == 0x8664, model                    # IMAGE_FILE_MACHINE_AMD64
        assert pe.characteristics & 0x2000, model             # IMAGE_FILE_DLL
        assert pe.timestamp == 0, model                       # no build time in the file
        assert set(pe.imported_dlls()) == SYSTEM_DLLS, (model, pe.imported_dlls())
        exported = set(pe.exported_names())
        assert exported == want, (model, sorted(exported ^ want))


def test_without_the_cross_compiler_the_fmus_have_linux64_only_and_the_build_says_so(tmp_path, monkeypatch, capsys):
    from usmforce.builder import native, versions
    host = versions.find_compiler
    monkeypatch.setattr(versions, "find_compiler", lambda t: host(t) if t is versions.HOST else None)
    assert native.main(["--dest", str(tmp_path), "--only", "ForceReference"]) == 0
    out = capsys.readouterr().out
    assert "win64 binaries not built: x86_64-w64-mingw32-gcc not found" in out
    with zipfile.ZipFile(tmp_path / "ForceReference.fmu") as zf:
        assert [n for n in zf.namelist() if n.startswith("binaries/")] == ["binaries/linux64/ForceReference.so"]


# ---- the project's C hosts built for win64 from the same sources, run under Wine ------------------
HERE = Path(__file__).resolve().parent
# The bound on a true (unquantised) variable's difference, as a fraction of its peak over the run.
# Measured (docs/native.md, "Across platforms"): a persistent 1-ulp change of one plant parameter
# (m, F_c or k_e; linux64 against linux64) grows in the 10 s loop to at most 4.6e-12 of the peak
# (PIDC's v_true; every other law and variable less). A libm result that differs between glibc and
# mingw-w64 differs in its last bit(s), which enters the loop like such a 1-ulp change; one 1 ms
# step calls libm about 100 times (5 plant sub-steps of RK4 with pow, exp and sin; the laws' pow
# and exp). If every call were a separate persistent 1-ulp source, their responses add up to
# 100 x 4.6e-12: the bound. It holds only while no quantised output differs (a different encoder
# count or ADC code is a step of 3e-7 m or 2.2e-4 N the laws act on), which the tests assert.
REL_BOUND = 100 * 4.6e-12


def wine() -> list[str]:
    """The command that runs a win64 program (Debian's wine64 package puts it in /usr/lib/wine)."""
    for cand in (shutil.which("wine64"), "/usr/lib/wine/wine64", shutil.which("wine")):
        if cand and os.access(cand, os.X_OK):
            return [cand]
    if os.environ.get("USMF_REQUIRE_WIN64") == "1":
        pytest.fail("USMF_REQUIRE_WIN64=1 but wine64 is not installed")
    pytest.skip("wine64 not found: the win64 hosts cannot run")


def winpath(p: Path) -> str:
    return "Z:" + str(Path(p).resolve()).replace("/", "\\")


@pytest.fixture(scope="session")
def wine_env(tmp_path_factory):
    """Wine in a prefix of this test session's own (WINEPREFIX in the session's temporary folder, shared by the
    xdist workers; never the user's ~/.wine), created once with `wineboot --init` under a lock, then its server
    kept for a minute after its last program (by default it ends 3 s after it, and each program then starts it
    again: 0.7-0.8 s of every run here, against 0.04 s); output always to files: wine's services keep the pipes
    of a process open for seconds after it ends."""
    need_win64()
    cmd = wine()
    shared = session_temp(tmp_path_factory)
    prefix = shared / "wine-prefix"
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(prefix))
    server = shutil.which("wineserver") or str(Path(cmd[0]).with_name("wineserver"))
    log = shared / "wineboot.log"
    with open(shared / "wine-prefix.lock", "w") as lock, open(log, "a") as out:
        fcntl.flock(lock, fcntl.LOCK_EX)          # one worker boots the prefix, the other waits for it
        prefix.mkdir(exist_ok=True)               # the server needs the folder; wineboot fills it
        # exit status 2: a server runs already for this prefix (the other worker's)
        proc = subprocess.run([server, "-p60"], stdout=out, stderr=subprocess.STDOUT, env=env, timeout=60)
        assert proc.returncode in (0, 2), log.read_text()
        booted = prefix / ".booted"   # (the registry files appear only when the kept server ends)
        if not booted.is_file():
            proc = subprocess.run([*cmd, "wineboot", "--init"], stdout=out, stderr=subprocess.STDOUT, env=env,
                                  timeout=300)
            assert proc.returncode == 0, log.read_text()
            booted.touch()
    return cmd, env


def run_to_file(cmd, out: Path, env=None, timeout=300) -> subprocess.CompletedProcess:
    with open(out, "w") as so, open(out.with_suffix(".err"), "w") as se:
        proc = subprocess.run(cmd, stdout=so, stderr=se, env=env, timeout=timeout)
    proc.stderr = out.with_suffix(".err").read_text()
    return proc


# the libraries each host links beyond libc (and libdl, libm on linux64): (linux64, win64). The SSP
# host's zlib (Debian zlib1g-dev, libz-mingw-w64-dev) is linked statically into the .exe: it
# imports no zlib1.dll, only KERNEL32.dll and msvcrt.dll
HOST_LIBS = {"fmi_host": ([], []), "fmi3_host": ([], []), "ssp_host": (["-lz"], ["-l:libz.a"])}


def need_mingw_zlib():
    from usmforce.builder.versions import WIN64
    found = subprocess.run([WIN64.compiler(), "-print-file-name=libz.a"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(found):
        if os.environ.get("USMF_REQUIRE_WIN64") == "1":
            pytest.fail("USMF_REQUIRE_WIN64=1 but mingw-w64's zlib is not installed (libz-mingw-w64-dev)")
        pytest.skip("mingw-w64's zlib not found (Debian: libz-mingw-w64-dev): the win64 SSP host cannot be built")


@pytest.fixture(scope="session")
def hosts(tmp_path_factory):
    """hosts(name, platform): tests/native/<name>.c built from the same source by gcc (linux64) or
    x86_64-w64-mingw32-gcc (win64), once per session (conftest.made_once)."""
    need_win64()
    from usmforce.builder.native import compiler
    from usmforce.builder.versions import WIN64

    def build(name: str, platform: str) -> Path:
        linux_libs, win_libs = HOST_LIBS[name]
        cc, exe, libs = ((compiler(), f"{name}-linux64", [*linux_libs, "-ldl", "-lm"]) if platform == "linux64"
                         else (WIN64.compiler(), f"{name}.exe", win_libs))
        return made_once(tmp_path_factory, exe, lambda path: compile_host(cc, name, path, libs))
    return build


def read_csv(path: Path):
    lines = path.read_text().splitlines()
    assert lines, f"{path} is empty"
    return lines[0].split(","), np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])


def compare_runs(what: str, names, ref: np.ndarray, other: np.ndarray, quantised) -> dict:
    """linux64 rows against win64 rows: the quantised outputs and the time equal bit for bit, every
    other variable within REL_BOUND of its peak; returns the first differing step and variable and
    the largest relative difference per variable (for the report)."""
    assert ref.shape == other.shape, what
    differs = ref != other
    rows = np.nonzero(differs.any(axis=1))[0]
    first = (int(rows[0]), [names[j] for j in np.nonzero(differs[rows[0]])[0]]) if rows.size else None
    rel = {}
    for j, name in enumerate(names):
        d = np.abs(ref[:, j] - other[:, j])
        if name in quantised:
            assert not d.any(), (f"{what}: the quantised output {name} differs from step {int(np.argmax(d > 0))} "
                                 f"(first difference: step {first[0]}, {first[1]}); the bound no longer applies")
            continue
        peak = np.max(np.abs(ref[:, j]))
        rel[name] = float(d.max() / peak) if peak else float(d.max())
        assert rel[name] <= REL_BOUND, (f"{what}: {name} differs by {rel[name]:.3g} of its peak "
                                        f"(bound {REL_BOUND:.3g}; first difference: step {first[0]}, {first[1]})")
    return {"first": first, "rel": rel}


def column(names, short: str) -> int:
    """The column of variable `short` in a fmi_host header (`f_true`) or an ssp_host one (`plant.f_true`)."""
    return next(j for j, n in enumerate(names) if n == short or n.endswith("." + short))


def assert_metrics_close(what, names, ref, other, window=(2.0, 10.0)) -> dict:
    """e_rms and e_max over the paper's window: on the measured force f equal (it is equal row by
    row); on the true force within the largest row difference of f_true (|d e_max| and |d e_rms|
    are at most max |d f_true|, by the triangle inequality). Returns the linux64 metrics."""
    from usmforce.experiments.metrics import tracking
    t, f_ref = ref[:, 0], column(names, "f_ref")
    out = {}
    for signal in ("f", "f_true"):
        j = column(names, signal)
        ma, mb = (tracking(t, r[:, j], r[:, f_ref], window) for r in (ref, other))
        tol = 0.0 if signal == "f" else float(np.max(np.abs(ref[:, j] - other[:, j])))
        for k in ("e_rms", "e_max"):
            assert abs(ma[k] - mb[k]) <= tol, (what, signal, k, ma[k], mb[k], tol)
        out[signal] = ma
    return out


QUANTISED = {"x", "f", "f_ref", "t", "time"}   # the encoder, the ADC, the reference (no libm on its path)


def win64_paper_loop(law: str, mode: str, x87: str, hosts, linux64_paper_loop, wine_env, tmp_path) -> Path:
    """fmi_host.exe under Wine with the win64 DLLs: the paper loop of `law` in `mode` at x87 precision `x87`,
    compared with the linux64 reference rows (the quantised outputs equal, the rest within REL_BOUND, the metrics
    close); returns the file of its rows."""
    cmd, env = wine_env
    what = f"{law} {mode} x87={x87}"
    lin, out = tmp_path / "linux64.csv", tmp_path / f"win64-x87-{x87}.csv"
    lin.write_text(linux64_paper_loop.rows(law, mode))
    args = paper_loop_args(law, linux64_paper_loop.dirs, mode, "win64", winpath)
    win = run_to_file([*cmd, winpath(hosts("fmi_host", "win64")), *args], out, env=dict(env, USMF_X87_PRECISION=x87))
    assert win.returncode == 0, win.stderr
    names, ref = read_csv(lin)
    names_w, other = read_csv(out)
    assert names_w == names and ref.shape == (PAPER_LOOP_STEPS + 1, len(names))
    report = compare_runs(what, names, ref, other, QUANTISED)
    metrics = assert_metrics_close(what, names, ref, other)
    print(f"{what}: first difference {report['first']}; largest relative "
          + ", ".join(f"{n} {r:.2g}" for n, r in report["rel"].items())
          + f"; e_rms f {metrics['f']['e_rms'] * 1e3:.4f} mN, f_true {metrics['f_true']['e_rms'] * 1e3:.4f} mN")
    return out


@pytest.mark.platform
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_the_paper_loop_under_wine_fmi2_equals_linux64_within_the_bound_and_fmi3_equals_fmi2(
        law, mode, hosts, linux64_paper_loop, wine_env, tmp_path):
    """Both FMI versions' Windows binaries under Wine, 10 s in both master orders, x87 precision 64 bits (mingw's
    start-up default): fmi_host.exe with the FMI 2.0 win64 DLLs against the linux64 reference rows (fmi_host with
    the .so files: win64_paper_loop), and fmi3_host.exe with the FMI 3.0 x86_64-windows DLLs against the FMI 2.0
    DLLs' rows, bit for bit (mingw-w64's libm in both; against linux64 the bound holds, not bit equality:
    docs/native.md "Across platforms")."""
    fmi2 = win64_paper_loop(law, mode, "64", hosts, linux64_paper_loop, wine_env, tmp_path)
    cmd, env = wine_env
    args = paper_loop3_args(law, linux64_paper_loop.fmi3_dirs(), mode, "x86_64-windows", winpath)
    fmi3 = run_to_file([*cmd, winpath(hosts("fmi3_host", "win64")), *args], tmp_path / "fmi3.csv", env=env)
    assert fmi3.returncode == 0, fmi3.stderr[-2000:]
    differs = first_difference(f"{law} {mode}: the FMI 3.0 DLLs against the FMI 2.0 DLLs under Wine",
                               fmi2.read_text(), (tmp_path / "fmi3.csv").read_text(), skip_header=True)
    assert differs is None, differs


@pytest.mark.platform
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws() if WHOLE_SUITE else ["BCITSMC"])
def test_at_x87_precision_53_bits_the_win64_fmi_host_equals_linux64_within_the_bound(law, mode, hosts,
                                                                                      linux64_paper_loop, wine_env,
                                                                                      tmp_path):
    """As the FMI 2.0 half above at x87 precision 53 bits (what a process of an MSVC-built tool has; the host sets
    it at start from USMF_X87_PRECISION, host_platform.h), for the paper's law (USMF_WHOLE_SUITE=1: every law, as
    docs/native.md measured): the setting changes how mingw-w64's libm and the x87 code compute, which every law's
    DLL shares; every law runs at 64 bits above."""
    win64_paper_loop(law, mode, "53", hosts, linux64_paper_loop, wine_env, tmp_path)


SSP_QUANTISED = {"time", "reference.f_ref", "plant.x", "plant.f"}   # ssp_host's names of QUANTISED


@pytest.mark.long
@pytest.mark.platform
@pytest.mark.system   # the slow tier: 24 runs of 6-10 s under Wine, about 40 s (the whole suite's 58: 100-150 s)
def test_the_paper_suite_in_the_win64_ssp_host_equals_linux64_within_the_bound(hosts, wine_env, tmp_path, monkeypatch):
    """The paper suite's sample (conftest.paper_suite_sample: every law in both orders, each part's plant and
    overrides; USMF_WHOLE_SUITE=1: all 58 runs; as tests/native/test_ssp_host.py runs it against the master) through
    ssp_host.exe under Wine, with
    the FMUs' win64 DLLs, against ssp_host with the linux64 .so files: per run the quantised outputs
    equal, the true variables within REL_BOUND of their peak, the metrics on the scenario's window
    close (assert_metrics_close); x87 at mingw's start-up precision (64 bits; the FMI host's test
    covers 53 bits too). Prints each run's first differing step and variable and the largest
    relative differences."""
    need_mingw_zlib()
    cmd, env = wine_env
    monkeypatch.chdir(ROOT)            # the scenarios' ./ssp/native is the checkout's build
    linux_host, win_host = hosts("ssp_host", "linux64"), hosts("ssp_host", "win64")
    assert PE(win_host.read_bytes()).imported_dlls() == ["KERNEL32.dll", "msvcrt.dll"]   # zlib linked in
    worst, n = {}, 0
    for run_id, sc, args in paper_suite_ssp_host_runs():
        lin, win = tmp_path / "linux64.csv", tmp_path / "win64.csv"
        # the Wine run and the linux64 run side by side: two processes, one per core
        with open(win, "w") as out, open(win.with_suffix(".err"), "w") as err:
            proc = subprocess.Popen([*cmd, winpath(win_host), *args, winpath(sc.system)], stdout=out, stderr=err, env=env)
            done = run_to_file([str(linux_host), *args, str(sc.system)], lin, env={})
            assert proc.wait(timeout=300) == 0, f"{run_id}: " + win.with_suffix(".err").read_text()
        assert done.returncode == 0, f"{run_id}: {done.stderr}"
        names, ref = read_csv(lin)
        names_w, other = read_csv(win)
        assert names_w == names and ref.shape == other.shape, run_id
        report = compare_runs(run_id, names, ref, other, SSP_QUANTISED)
        metrics = assert_metrics_close(run_id, names, ref, other, sc.metrics_window)
        for name, r in report["rel"].items():
            worst[name] = max(worst.get(name, 0.0), r)
        print(f"{run_id}: first difference {report['first']}; largest relative "
              + ", ".join(f"{k} {r:.2g}" for k, r in report["rel"].items())
              + f"; e_rms f {metrics['f']['e_rms'] * 1e3:.4f} mN, f_true {metrics['f_true']['e_rms'] * 1e3:.4f} mN")
        n += 1
    assert n == PAPER_SAMPLE_RUNS
    print("largest relative difference over the suite: " + ", ".join(f"{k} {r:.2g}" for k, r in worst.items()))


@pytest.mark.platform
def test_wine_runs_in_the_sessions_own_prefix(wine_env):
    """The prefix the win64 tests use is the session's (booted by wine_env), not one in the home folder: a new
    machine has none there (the defect of issue 31: `wineserver: chdir to ~/.wine`)."""
    cmd, env = wine_env
    prefix = Path(env["WINEPREFIX"])
    assert (prefix / ".booted").is_file() and (prefix / "drive_c").is_dir()
    assert not prefix.is_relative_to(Path.home()) and not (Path.home() / ".wine").exists()
