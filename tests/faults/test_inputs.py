"""Bad input: one clear error line naming the file, the field and what is wrong, exit code 2, and the
earlier result of the same name untouched.

Extends tests/system/test_cli.py (which covers malformed TOML, unknown key, a wrong top-level
type, negative stop time, a step not dividing the stop time, NaN, an unknown variant, unknown
overrides, m < 0, n < 1, a missing parameter set and an unknown shape) with: errors in a `base`
file, wrong types inside tables, Inf, zero step, zero mass, controller gains outside their
admissible ranges, bad controller FMUs (missing, not a zip, no binary for this platform, wrong
interface), broken SSDs and .ssv files. Every bad scenario is named like an earlier good run
("kept") and writes into the same results folder.

The CLI runs in this process (`usmforce.cli.main`): an uncaught exception would fail the test, and
the temporary folder is redirected so that left-over extraction folders can be counted.
"""
from __future__ import annotations

import re
import shutil
import tempfile
import zipfile
from pathlib import Path

import pytest

from faultkit import BASE, ROOT, cli, leftovers, one_clear_line
from usmforce.cli import main

FMUS = ROOT / "fmus"
SSP = ROOT / "ssp"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """Broken files next to a good run 'kept' (0.2 s) in lab/res."""
    d = tmp_path_factory.mktemp("inputs")
    good = d / "good.toml"
    good.write_text(f'base = "{BASE}"\nname = "kept"\nstop_time = 0.2\nmetrics_window = [0.0, 0.2]\n')
    p = cli("run", good, "--out", d / "res", tmpdir=d / "tmp")
    assert p.returncode == 0, p.stderr
    # FMUs: not a zip; no binaries; only a Windows binary; x in a force unit (mm would be converted)
    (d / "notzip.fmu").write_text("this is not an FMU\n")
    _copy_zip(FMUS / "ITSMC.fmu", d / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    _copy_zip(FMUS / "ITSMC.fmu", d / "winonly.fmu", drop=lambda n: n.startswith("binaries/linux64/"))
    _copy_zip(FMUS / "ITSMC.fmu", d / "x_in_mN.fmu", edit=lambda n, b: re.sub(
        rb'(<ScalarVariable name="x" [^>]*causality="input"[^>]*>\s*<Real start="0") unit="m"', rb'\1 unit="mN"',
        b.replace(b"<UnitDefinitions>", b'<UnitDefinitions><Unit name="mN"><BaseUnit kg="1" m="1" s="-2" '
                                        b'factor="0.001"/></Unit>'))
        if n == "modelDescription.xml" else b)
    # SSD folders, each with one defect (FMUs linked, not copied)
    edits = {
        "schema": ("SystemStructure.ssd", "<ssd:Connections>", "<ssd:Wires>", "</ssd:Connections>", "</ssd:Wires>"),
        "xml": ("SystemStructure.ssd", "</ssd:System>", "</ssd:Sys>"),
        "component": ("SystemStructure.ssd", 'startElement="plant" startConnector="x"', 'startElement="stage" startConnector="x"'),
        "connector": ("SystemStructure.ssd", 'startElement="plant" startConnector="x"', 'startElement="plant" startConnector="pos"'),
        "fmu_connector": ("SystemStructure.ssd", '<ssd:Connector name="x" kind="output">', '<ssd:Connector name="x_pos" kind="output">',
                          'startElement="plant" startConnector="x"', 'startElement="plant" startConnector="x_pos"'),
        "source": ("SystemStructure.ssd", "resources/USMPlant.fmu", "resources/Plant.fmu"),
        "ssv_bound": ("resources/plant_nominal.ssv", 'name="c"', 'name="damping"'),
    }
    for name, (rel, *pairs) in edits.items():
        _ssp_copy(d / f"ssp_{name}")
        f = d / f"ssp_{name}" / rel
        text = f.read_text()
        for old, new in zip(pairs[::2], pairs[1::2]):
            assert old in text, (name, old)
            text = text.replace(old, new)
        f.write_text(text)
    # parameter sets: an unknown variable; one that fails the schema
    nominal = (SSP / "resources" / "plant_nominal.ssv").read_text()
    (d / "unknown_var.ssv").write_text(nominal.replace('name="c"', 'name="damping"'))
    (d / "not_ssv.ssv").write_text(nominal.replace("<ssv:Parameters>", "<ssv:Params>").replace("</ssv:Parameters>", "</ssv:Params>"))
    files = {f: (d / "res" / "kept" / f).read_bytes() for f in ("timeseries.csv", "metrics.json")}
    return d, files


def _copy_zip(src: Path, dest: Path, drop=lambda n: False, edit=lambda n, b: b) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if not drop(item.filename):
                data = zin.read(item.filename)
                new = edit(item.filename, data)
                if item.filename == "modelDescription.xml":
                    assert new != data or edit(item.filename, b"") == b""
                zout.writestr(item, new)


def _ssp_copy(dest: Path) -> None:
    (dest / "resources").mkdir(parents=True)
    for f in SSP.glob("*.ssd"):
        shutil.copy(f, dest)
    for f in (SSP / "resources").iterdir():
        if f.suffix == ".ssv":
            shutil.copy(f, dest / "resources")
        elif f.suffix == ".fmu":
            (dest / "resources" / f.name).symlink_to(f)


# (id, scenario body ({d} = the lab folder), expected text in the message)
CASES = [
    # TOML and types
    ("table_entry_type", '[plant]\nm = "heavy"', "key 'plant.m': expected a number, got str 'heavy'"),
    ("table_type", "plant = 3", "key 'plant': expected a table of parameter values, got 3"),
    ("variant_type", "variant = 3", "key 'variant': expected a string, got int 3"),
    ("bool_is_not_a_number", "stop_time = true", "key 'stop_time': expected a number, got bool True"),
    ("record_type", 'record = "plant.f"', "key 'record': expected a list of 'component.output' strings"),
    ("mode", 'mode = "newton"', "key 'mode': 'newton'; use 'gauss-seidel' or 'jacobi'"),
    # ranges
    ("inf_stop", "stop_time = inf", "key 'stop_time': inf is not finite"),
    ("inf_gain", "[controller]\nxi_1 = -inf", "key 'controller.xi_1': -inf is not finite"),
    ("zero_step", "step_size = 0.0", "key 'step_size': must be > 0, got 0.0"),
    ("negative_step", "step_size = -0.001", "key 'step_size': must be > 0, got -0.001"),
    ("zero_mass", "[plant]\nm = 0.0", "m = 0.0 kg is outside its admissible range (0, inf)"),
    ("zero_nominal_mass", "[controller]\nm_n = 0.0", "m_n = 0.0 kg is outside its admissible range (0, inf)"),
    ("rho_above_1", "[controller]\nrho = 1.5", "rho = 1.5 is outside its admissible range (0, 1)"),
    ("rho_zero_itsmc", 'variant = "ITSMC"\n[controller]\nrho = 0.0', "rho = 0.0 is outside its admissible range (0, 1)"),
    ("negative_pid_gain", 'variant = "PIDC"\n[controller]\nK_P = -1.0', "K_P = -1.0 V/m is outside its admissible range [0, inf)"),
    ("travel", "[plant]\nx_min = 0.01", "stage travel: x_min = 0.01 m must be < x_max = 0.0095 m"),
    ("adc_bits_integer", "[plant]\nadc_bits = 12.5", "adc_bits is an Integer; got 12.5"),
    ("gain_of_other_law", 'variant = "ITSMC"\n[controller]\nxi_1 = 10.0', "override controller.xi_1: ITSMC.fmu has no parameter 'xi_1'"),
    # controller FMUs
    ("missing_fmu", 'controller_fmu = "{d}/nowhere.fmu"', "controller FMU {d}/nowhere.fmu: no such file"),
    ("not_a_zip", 'controller_fmu = "{d}/notzip.fmu"', "{d}/notzip.fmu: not a zip archive (an FMU must be a zip file)"),
    ("no_binaries", 'controller_fmu = "{d}/nobin.fmu"',
     "{d}/nobin.fmu: has no binary for this platform (binaries/linux64/ITSMC.so missing; binaries for: none)"),
    ("windows_only", 'controller_fmu = "{d}/winonly.fmu"', "binaries/linux64/ITSMC.so missing; binaries for: win64"),
    ("plant_as_controller", f'controller_fmu = "{FMUS}/USMPlant.fmu"',
     "USMPlant.fmu: not a controller FMU with the usmforce interface: 'x' is output, must be input; "
     "'f' is output, must be input; missing input 'f_ref' [N]; 'u' is input, must be output"),
    ("wrong_unit", 'controller_fmu = "{d}/x_in_mN.fmu"', "x_in_mN.fmu: not a controller FMU with the usmforce interface: 'x': unit 'mN' is defined in the FMU as {{'kg': 1, 'm': 1, 's': -2}} in SI base units, not as m"),
    # SSDs and .ssv files
    ("ssd_schema", 'system = "{d}/ssp_schema"', "{d}/ssp_schema/SystemStructure.ssd: fails the SSP 1.0 schema: ERROR (line "),
    ("ssd_xml", 'system = "{d}/ssp_xml"', "{d}/ssp_xml/SystemStructure.ssd: not well-formed XML"),
    ("ssd_component", 'system = "{d}/ssp_component"', "SystemStructure.ssd: connection stage.x -> controller.x names the missing component 'stage'"),
    ("ssd_connector", 'system = "{d}/ssp_connector"', "SystemStructure.ssd: connection plant.pos -> controller.x: component 'plant' has no connector 'pos'"),
    ("ssd_connector_not_in_fmu", 'system = "{d}/ssp_fmu_connector"', "SystemStructure.ssd: connector plant.x_pos does not exist in USMPlant.fmu"),
    ("ssd_source", 'system = "{d}/ssp_source"', "component 'plant' references 'resources/Plant.fmu', which does not exist"),
    ("ssd_bound_ssv_unknown_var", 'system = "{d}/ssp_ssv_bound"',
     "a parameter binding of component 'plant' ({d}/ssp_ssv_bound/resources/plant_nominal.ssv) sets 'damping', which USMPlant.fmu does not have"),
    ("ssv_unknown_var", '[parameter_sets]\nplant = ["membrane_1layer", "{d}/unknown_var.ssv"]',
     "override plant.damping (set by {d}/unknown_var.ssv): USMPlant.fmu has no parameter 'damping'"),
    ("ssv_schema", '[parameter_sets]\nplant = ["{d}/not_ssv.ssv"]', "{d}/not_ssv.ssv: fails the SSP 1.0 schema"),
    ("no_system", 'system = "{d}/nowhere"', "{d}/nowhere: no such SSD folder or .ssp archive"),
]


def run_in_process(capsys, monkeypatch, tmp: Path, *args):
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("name,body,needle", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_clear_error_and_keeps_the_earlier_result(lab, tmp_path, capsys, monkeypatch,
                                                                        name, body, needle):
    d, files = lab
    sc = tmp_path / f"{name}.toml"
    head = "" if body.startswith("stop_time") else "stop_time = 0.2\n"
    sc.write_text(f'base = "{BASE}"\nname = "kept"\n{head}metrics_window = [0.0, 0.2]\n'
                  + body.format(d=d) + "\n")
    code, err = run_in_process(capsys, monkeypatch, tmp_path / "tmp", "run", sc, "--out", d / "res")
    assert code == 2
    one_clear_line(err)
    assert err.startswith("usmforce run: error: ")
    assert needle.format(d=d) in err
    assert str(sc) in err                                            # names the scenario file
    for f, content in files.items():
        assert (d / "res" / "kept" / f).read_bytes() == content       # the earlier result survives
    assert leftovers(tmp_path / "tmp") == []                          # no extraction folder left


def test_errors_in_a_base_file_name_that_file(tmp_path, capsys, monkeypatch):
    broken = tmp_path / "broken_base.toml"
    broken.write_text(f'base = "{BASE}"\nstop_time = = 1\n')
    typo = tmp_path / "typo_base.toml"
    typo.write_text(f'base = "{BASE}"\nstep_sise = 0.001\n')
    for base, needle in ((broken, "malformed TOML"), (typo, "unknown key 'step_sise'")):
        sc = tmp_path / f"on_{base.stem}.toml"
        sc.write_text(f'base = "{base}"\nstop_time = 0.2\n')
        code = main(["run", str(sc), "--out", str(tmp_path / "res")])
        err = one_clear_line(capsys.readouterr().err)
        assert code == 2 and f"{base}: {needle}" in err
    assert not (tmp_path / "res").exists() or not any((tmp_path / "res").iterdir())


def test_bad_suite_entry_names_the_suite_run_and_runs_nothing(tmp_path, capsys):
    suite = tmp_path / "bad_suite.toml"
    suite.write_text(f'title = "bad"\nbase = "{BASE}"\n[[runs]]\nid = "fine"\nstop_time = 0.2\nmetrics_window = [0.0, 0.2]\n'
                     '[[runs]]\nid = "typo"\nstop_tim = 0.2\n')
    code = main(["suite", str(suite), "--out", str(tmp_path / "res")])
    err = one_clear_line(capsys.readouterr().err)
    assert code == 2
    assert f"{suite}: runs[1] (id 'typo'): unknown key 'stop_tim'" in err
    assert not (tmp_path / "res").exists()   # checked before anything runs


def test_missing_scenario_file(tmp_path, capsys):
    code = main(["run", str(tmp_path / "nothing.toml")])
    err = one_clear_line(capsys.readouterr().err)
    assert code == 2 and f"{tmp_path / 'nothing.toml'}: no such file" in err


@pytest.mark.parametrize("case,content,needle", [
    ("device_as_base", None, "not a regular file"),
    ("too_large", "# " + "x" * (1 << 20) + "\n", "larger than 1048576 bytes"),
    ("nested_too_deeply", "a = " + "[" * 200_000 + "]" * 200_000 + "\n", "nested too deeply"),
    ("not_utf8", b"description = \"\xff\xfe\"\n", "not UTF-8 text"),
])
def test_scenario_files_that_cannot_be_scenarios_are_input_errors(tmp_path, case, content, needle):
    """A scenario file that is a device (reading /dev/zero never ends), huge, nested past the parser's recursion
    or not text is refused as an input error (exit 2, one line naming the file), before anything is read
    without limit; before, /dev/zero grew the process to the OOM killer and deep nesting was exit 4."""
    sc = tmp_path / f"{case}.toml"
    if content is None:
        sc.write_text('base = "/dev/zero"\n')
        bad = "/dev/zero"
    else:
        sc.write_bytes(content if isinstance(content, bytes) else content.encode())
        bad = str(sc)
    p = cli("run", sc, "--out", tmp_path / "res", tmpdir=tmp_path / "tmp")
    assert p.returncode == 2, p.stderr
    err = one_clear_line(p.stderr)
    assert bad in err and needle in err, err
