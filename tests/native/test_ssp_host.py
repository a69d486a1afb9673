"""The native system run from its SSP by a host with no Python in its process (issue 15).

tests/native/ssp_host.c reads the SSD, the bound .ssv sets and each FMU's modelDescription.xml
with its own small XML reader, unzips the FMUs (its own zip reader, zlib's inflate), dlopen()s the native
binaries and runs the master's Gauss-Seidel or Jacobi schedule; it shares no code with the
project. Each run here is compared, every row and every column bit for bit, with the project's
master (usmforce.cosim.master.simulate on usmforce.cosim.system.component_specs of the same SSP
folder). The host runs in an empty environment (env={}: no PATH, no LD_PRELOAD, no PYTHONHOME),
and its memory map, read from /proc while it is paused after the last step with every FMU still
loaded, holds no libpython.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import PAPER_SAMPLE_RUNS, ROOT, SSP_DIR, paper_suite_ssp_host_runs
from usmforce.controllers import LAWS
from usmforce.cosim.master import SimulationError, simulate
from usmforce.cosim.system import component_specs
from usmforce.experiments.run import simulate_scenario
from usmforce.errors import ScenarioError
from usmforce.ssp import SspError
from usmforce.ssp.read import SspFolder

NATIVE = SSP_DIR / "native"
ARCHIVE = NATIVE / "usmforce.ssp"
SOURCE = ROOT / "tests" / "native" / "ssp_host.c"
TABLE2 = {"reference": {"frequency": 1.0}, "controller": {"k_i": 0.0}}   # Table II at 1 Hz
MODES = {"gauss-seidel": [], "jacobi": ["--jacobi"]}


@pytest.fixture(scope="session")
def host(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: tests/native/ssp_host.c cannot be compiled")
    if not (NATIVE / "resources" / "USMPlant.fmu").is_file():
        pytest.fail(f"{NATIVE}: no native FMUs: run `usmforce build` (make test does)")
    exe = tmp_path_factory.mktemp("ssp_host") / "ssp_host"
    proc = subprocess.run([gcc, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                           "-o", str(exe), str(SOURCE), "-ldl", "-lm", "-lz"], capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling {SOURCE.name} failed:\n{proc.stderr}"
    return exe


def run_host(host, *args, check=True):
    proc = subprocess.run([str(host), *map(str, args)], capture_output=True, text=True, env={}, timeout=120)
    if check:
        assert proc.returncode == 0 and proc.stderr == "", f"ssp_host exit {proc.returncode}: {proc.stderr}"
    return proc


def parse_csv(text: str):
    lines = text.splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])  # %.17g: exact


def master(system, law, mode, overrides=None, stop=None, step=1e-3):
    with SspFolder(system) as folder:
        desc = folder.ssd(law)
        specs = component_specs(desc, overrides)
        return simulate(specs, desc.stop if stop is None else stop, step, mode=mode)


def assert_rows_equal(names, data, ref):
    assert names == ref.names
    assert data.shape == ref.data.shape
    bad = np.argwhere(data != ref.data)
    assert bad.size == 0, (f"{len(bad)} values differ, first row {bad[0][0]} column {ref.names[bad[0][1]]}: "
                           f"host {data[tuple(bad[0])]!r}, master {ref.data[tuple(bad[0])]!r}")


def test_the_native_ssp_has_every_controller_variant():
    with SspFolder(NATIVE) as folder:
        assert set(folder.variants()) == set(LAWS)


@pytest.mark.parametrize("mode", sorted(MODES))
@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_variant_from_the_ssp_folder_equals_the_master_bit_for_bit(host, law, mode):
    """The SSD's own bindings, nothing set: 2 s of each variant, both orders."""
    names, data = parse_csv(run_host(host, "--variant", law, *MODES[mode], "--stop", "2", NATIVE).stdout)
    ref = master(NATIVE, law, mode, stop=2.0)
    assert len(ref.data) == 2001
    assert_rows_equal(names, data, ref)
    # the loop really ran: the contact force follows the reference, the command moves
    f_true, f_ref = ref.column("plant.f_true"), ref.column("reference.f_ref")
    assert np.ptp(f_ref) > 0.05 and np.max(np.abs(f_true - f_ref)[ref.time >= 1.0]) < 0.02
    assert np.ptp(ref.column("controller.u")) > 0.1


def test_the_default_experiment_is_the_ssds(host):
    """No --stop: the SSD's DefaultExperiment, 0 to 10 s, 10^4 steps."""
    names, data = parse_csv(run_host(host, NATIVE).stdout)
    with SspFolder(NATIVE) as folder:
        assert (folder.ssd().start, folder.ssd().stop) == (0.0, 10.0)
    assert_rows_equal(names, data, master(NATIVE, None, "gauss-seidel"))


@pytest.mark.long
def test_the_paper_suite_equals_the_master_bit_for_bit(host, monkeypatch):
    """The paper suite's sample (conftest.paper_suite_sample: every law in both orders, each part's plant and
    overrides; USMF_WHOLE_SUITE=1: every run) on the native flavour, at full length, for its first noise seed
    (the other seeds differ only in the plant's seed value):
    the host given the scenario's variant, order, stop time and parameter values (its .ssv overlays
    and overrides as --set) = usmforce.experiments.run.simulate_scenario."""
    monkeypatch.chdir(ROOT)            # the scenarios' ./ssp/native is the checkout's build
    n = 0
    for run_id, sc, args in paper_suite_ssp_host_runs():
        assert sc.system == NATIVE and sc.controller_fmu is None and sc.record is None
        # the host has no timing options: the paper runs need none
        assert (sc.command_delay, sc.zero_start, tuple(sc.dropout)) == (0, False, ()), run_id
        names, data = parse_csv(run_host(host, *args, sc.system).stdout)
        ref = simulate_scenario(sc)
        assert names == ref.names and data.shape == ref.data.shape, run_id
        bad = np.argwhere(data != ref.data)
        assert bad.size == 0, f"{run_id}: first difference row {bad[0][0]}, column {ref.names[bad[0][1]]}"
        n += 1
    assert n == PAPER_SAMPLE_RUNS


@pytest.mark.parametrize("mode", sorted(MODES))
def test_the_archive_with_overrides_and_another_step_equals_the_master(host, mode):
    """The .ssp archive, --set (a Real of each of two components and the plant's Integer seed),
    --stop and --step 2^-9 s: the same values through the master's overrides."""
    overrides = {"reference": {"frequency": 1.0}, "controller": {"k_i": 0.0}, "plant": {"seed": 7, "c": 5.5}}
    sets = [arg for comp, values in overrides.items() for name, value in values.items()
            for arg in ("--set", f"{comp}.{name}={value!r}")]
    step = 2.0 ** -9
    names, data = parse_csv(run_host(host, "--variant", "ITSMC", *MODES[mode], "--stop", "1.5", "--step", repr(step),
                                     *sets, ARCHIVE).stdout)
    ref = master(ARCHIVE, "ITSMC", mode, overrides, stop=1.5, step=step)
    assert len(ref.data) == 769
    assert_rows_equal(names, data, ref)
    plain = master(ARCHIVE, "ITSMC", mode, stop=1.5, step=step)   # the overrides did change the run
    assert not np.array_equal(plain.column("plant.f"), ref.column("plant.f"))


def test_gauss_seidel_and_jacobi_differ_by_the_command_delay(host):
    """Not the same schedule under two names: in Jacobi the plant gets the command one step late."""
    names, gs = parse_csv(run_host(host, "--stop", "0.05", NATIVE).stdout)
    _, ja = parse_csv(run_host(host, "--stop", "0.05", "--jacobi", NATIVE).stdout)
    u = names.index("controller.u")
    others = [j for j in range(len(names)) if j != u]
    # row 0: the same plant and reference; Jacobi's command is the controller's initial output 0 V,
    # Gauss-Seidel's the u_0 the controller computed from them
    assert np.array_equal(gs[0, others], ja[0, others]) and ja[0, u] == 0.0 != gs[0, u]
    assert not np.array_equal(gs[1:, others], ja[1:, others])


def test_no_python_in_the_host_process(host, tmp_path):
    """Paused after the last step, every FMU still loaded: /proc/<pid>/maps holds the native FMU
    binaries and no libpython (nor anything else of Python); the environment is empty."""
    out = tmp_path / "rows.csv"
    with open(out, "w") as stdout:
        proc = subprocess.Popen([str(host), "--pause", "--stop", "0.5", NATIVE], stdin=subprocess.PIPE,
                                stdout=stdout, stderr=subprocess.PIPE, text=True, env={})
        try:
            line = proc.stderr.readline()
            assert line.startswith("ssp_host: paused"), line + proc.stderr.read()
            with open(f"/proc/{proc.pid}/maps") as f:
                maps = f.read()
            with open(f"/proc/{proc.pid}/environ", "rb") as f:
                environ = f.read()
            proc.stdin.write("\n")
            proc.stdin.flush()
            proc.stdin.close()
            assert proc.wait(timeout=60) == 0, proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    paths = {line.split(maxsplit=5)[5] for line in maps.splitlines() if len(line.split(maxsplit=5)) == 6}
    for model in ("ForceReference", "BCITSMC", "USMPlant"):
        assert any(p.endswith(f"/binaries/linux64/{model}.so") for p in paths), (model, sorted(paths))
    assert not [p for p in paths if "python" in p.lower()], sorted(paths)
    assert environ == b""
    names, data = parse_csv(out.read_text())
    assert_rows_equal(names, data, master(NATIVE, "BCITSMC", "gauss-seidel", stop=0.5))


def test_the_temporary_folders_are_removed(host, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run([str(host), "--stop", "0.01", ARCHIVE], capture_output=True, text=True,
                          env={"TMPDIR": str(tmp)}, timeout=60)
    assert proc.returncode == 0, proc.stderr
    bad = run_host(host, "--set", "plant.m=-1", NATIVE, check=False)   # an error exit cleans up too
    assert bad.returncode == 4
    assert list(tmp.iterdir()) == []


# ---- errors: one clear line on stderr, a non-zero exit --------------------------------------------
@pytest.fixture
def copy(tmp_path):
    """A copy of ssp/native's SSDs in tmp_path, its resources/ a symbolic link to the original's."""
    for ssd in NATIVE.glob("*.ssd"):
        shutil.copy(ssd, tmp_path / ssd.name)
    os.symlink(NATIVE / "resources", tmp_path / "resources")
    return tmp_path


def error_line(proc, code):
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("ssp_host: "), proc.stderr
    return lines[0].removeprefix("ssp_host: ")


def edit(path, old, new):
    text = path.read_text()
    assert text.count(old) == 1, old
    path.write_text(text.replace(old, new))


def test_an_unknown_parameter_is_the_masters_error(host):
    msg = error_line(run_host(host, "--set", "plant.zzz=1", NATIVE, check=False), 3)
    with pytest.raises(ScenarioError) as err:
        master(NATIVE, None, "gauss-seidel", {"plant": {"zzz": 1.0}})
    # the master adds the close matches and the FMU's parameters after the C host's message
    assert msg == "override plant.zzz: USMPlant.fmu has no parameter 'zzz'"
    assert str(err.value).startswith(msg + "; known: ")
    msg = error_line(run_host(host, "--set", "plantx.m=1", NATIVE, check=False), 3)
    assert msg == "--set names the unknown component 'plantx'; components: reference, controller, plant"


def test_an_unknown_parameter_in_a_bound_ssv_is_an_error(host, copy):
    (copy / "extra.ssv").write_text((NATIVE / "resources" / "plant_nominal.ssv").read_text().replace(
        '<ssv:Parameter name="m">', '<ssv:Parameter name="zzz"><ssv:Real value="1.0"/></ssv:Parameter>\n'
                                    '    <ssv:Parameter name="m">'))
    edit(copy / "SystemStructure.ssd", 'source="resources/plant_nominal.ssv"', 'source="extra.ssv"')
    msg = error_line(run_host(host, copy, check=False), 3)
    with pytest.raises(SspError) as err:
        master(copy, None, "gauss-seidel")
    assert msg == str(err.value)
    assert "a parameter binding of component 'plant'" in msg and "sets 'zzz', which USMPlant.fmu does not have" in msg


def test_an_invalid_parameter_value_is_the_fmus_reason(host):
    msg = error_line(run_host(host, "--set", "plant.m=-1", NATIVE, check=False), 4)
    with pytest.raises(SimulationError) as err:
        master(NATIVE, None, "gauss-seidel", {"plant": {"m": -1.0}}, stop=0.01)
    reason = "plant: invalid parameter: m = -1.0 kg is outside its admissible range (0, inf)"
    assert reason in msg and reason in str(err.value)
    assert msg.startswith("FMU 'plant' (USMPlant.fmu): setting m = -1 (status Error) failed")


def test_a_boolean_parameter_in_a_bound_ssv_is_not_supported(host, copy):
    (copy / "extra.ssv").write_text((NATIVE / "resources" / "plant_nominal.ssv").read_text().replace(
        '<ssv:Real value="0.05" unit="kg"/>', '<ssv:Boolean value="true"/>', 1))
    edit(copy / "SystemStructure.ssd", 'source="resources/plant_nominal.ssv"', 'source="extra.ssv"')
    msg = error_line(run_host(host, copy, check=False), 3)
    assert msg.startswith(f"{copy}/extra.ssv:") and msg.endswith(
        "parameter 'm' is <ssv:Boolean>: only Real and Integer values are supported"), msg


def test_a_missing_fmu(host, copy):
    edit(copy / "SystemStructure.ssd", 'source="resources/USMPlant.fmu"', 'source="resources/Missing.fmu"')
    msg = error_line(run_host(host, copy, check=False), 3)
    assert msg.startswith(f"{copy}/SystemStructure.ssd: component 'plant' references 'resources/Missing.fmu', "
                          "which does not exist")
    with pytest.raises(SspError, match="component 'plant' references 'resources/Missing.fmu', which does not exist"):
        master(copy, None, "gauss-seidel")


def test_a_file_that_is_not_an_fmu(host, copy):
    (copy / "Broken.fmu").write_bytes(b"not a zip")
    edit(copy / "SystemStructure.ssd", 'source="resources/USMPlant.fmu"', 'source="Broken.fmu"')
    assert error_line(run_host(host, copy, check=False), 3) == f"{copy}/Broken.fmu: not a zip archive, so not an FMU"


def corrupted(fmu: Path, where: Path) -> Path:
    """The FMU with one byte of its first entry's deflated data (modelDescription.xml) changed."""
    data = bytearray(fmu.read_bytes())
    with zipfile.ZipFile(fmu) as zf:
        first = zf.infolist()[0]
    at = first.header_offset + 30 + len(first.filename.encode()) + len(first.extra)
    data[at + first.compress_size // 2] ^= 0x55
    where.write_bytes(bytes(data))
    return where


def escaping(where: Path) -> Path:
    """A zip archive with an entry named ../escaped.txt."""
    with zipfile.ZipFile(where, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
        zf.writestr("../escaped.txt", "outside")
    return where


@pytest.mark.parametrize("case, expected", [
    ("corrupted", r"a broken FMU: modelDescription\.xml: (its deflated data do not inflate|CRC-32 mismatch)"),
    ("escaping", r"a broken FMU: an entry named '\.\./escaped\.txt' outside the folder")])
def test_a_broken_fmu_archive_is_refused_by_the_zip_reader(host, copy, case, expected):
    bad = corrupted(NATIVE / "resources" / "USMPlant.fmu", copy / "Bad.fmu") if case == "corrupted" else escaping(copy / "Bad.fmu")
    edit(copy / "SystemStructure.ssd", 'source="resources/USMPlant.fmu"', 'source="Bad.fmu"')
    msg = error_line(run_host(host, copy, check=False), 3)
    assert re.fullmatch(re.escape(f"{bad}: ") + expected, msg), msg


BAD_SSDS = {
    "malformed XML": ("</ssd:Connections>", "</ssd:Connection>",
                      "SystemStructure.ssd:62: not well-formed XML (or not supported by this reader): "
                      "end tag </ssd:Connection> does not match <ssd:Connections> of line 57"),
    "nested system": ("<ssd:Elements>", '<ssd:Elements><ssd:System name="inner"/>',
                      "SystemStructure.ssd:4: <ssd:System> not supported: nested systems"),
    "inline values": ('<ssd:ParameterBinding source="resources/plant_nominal.ssv"/>',
                      '<ssd:ParameterBinding><ssd:ParameterValues/></ssd:ParameterBinding>',
                      "<ssd:ParameterValues> not supported: inline parameter values (use a .ssv file)"),
    "parameter connector": ('<ssd:Connector name="f_ref" kind="output">', '<ssd:Connector name="f_ref" kind="parameter">',
                            "connector reference.f_ref has kind 'parameter': only input and output connectors are supported"),
    "transformation": ('endElement="plant" endConnector="u"/>',
                       'endElement="plant" endConnector="u"><ssc:LinearTransformation factor="2"/></ssd:Connection>',
                       "<ssc:LinearTransformation> not supported: transformations on a connection"),
    "unit conversion": ('<ssd:Connector name="u" kind="output">\n            <ssc:Real unit="V"/>',
                        '<ssd:Connector name="u" kind="output">\n            <ssc:Real unit="mV"/>',
                        "connection controller.u [mV] -> plant.u [V]: unit conversion is not supported"),
    "unknown attribute": ('<ssd:Component name="plant"', '<ssd:Component prefix="p" name="plant"',
                          "<ssd:Component> has the attribute prefix, which this host does not support"),
    "undefined entity": ('name="usmforce"', 'name="usm&force;"', "undefined entity"),
    "wrong namespace": ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"',
                        'xmlns:ssd="http://ssp-standard.org/SSP2/SystemStructureDescription"',
                        "the root element is <ssd:SystemStructureDescription>, not an SSP 1.0"),
    "DTD": ("<?xml version='1.0' encoding='UTF-8'?>", "<?xml version='1.0' encoding='UTF-8'?><!DOCTYPE x>",
            "SystemStructure.ssd:1: not well-formed XML (or not supported by this reader): a DOCTYPE (DTDs are not supported)"),
    "unbound prefix": ("<ssd:Units>", "<ssd:Units><q:Unit/>", "element <q:Unit>: its namespace prefix is not declared"),
    "dangling connection": ('endElement="controller" endConnector="x"', 'endElement="controller" endConnector="y"',
                            "connection plant.x -> controller.y: component 'controller' has no connector 'y'"),
}


@pytest.mark.parametrize("case", sorted(BAD_SSDS))
def test_a_bad_ssd_is_rejected_with_a_clear_message(host, copy, case):
    old, new, expected = BAD_SSDS[case]
    edit(copy / "SystemStructure.ssd", old, new)
    msg = error_line(run_host(host, copy, check=False), 3)
    assert msg.startswith(f"{copy}/SystemStructure.ssd") and expected in msg, msg


def test_the_pythonfmu_flavour_is_refused_with_the_reason(host):
    msg = error_line(run_host(host, SSP_DIR, check=False), 3)
    assert msg.endswith("ForceReference.fmu: needs an execution tool (needsExecutionTool=\"true\": a pythonfmu FMU "
                        "needs a CPython in the host); this host runs FMUs without one: use the native flavour (ssp/native)")


def test_usage_errors(host):
    with SspFolder(NATIVE) as folder, pytest.raises(SspError) as err:
        folder.ssd("NOPE")
    assert error_line(run_host(host, "--variant", "NOPE", NATIVE, check=False), 3) == str(err.value)
    assert str(err.value).endswith("unknown controller variant 'NOPE'; available: BCITSMC, FPI, ITSMC, PIDC, SMCC")
    assert "is not a non-negative whole number of steps of 0.001 s" in error_line(
        run_host(host, "--stop", "0.0105", NATIVE, check=False), 2)
    assert error_line(run_host(host, "/no/such/ssp", check=False), 3) == \
        "/no/such/ssp: no such SSD folder, .ssp archive or .ssd file"
    assert error_line(run_host(host, "--set", "plant.seed=3.5", NATIVE, check=False), 3) == \
        "plant.seed is an Integer in USMPlant.fmu; got 3.5"
    assert error_line(run_host(host, "--bogus", NATIVE, check=False), 2).startswith("unknown option --bogus (usage: ")
