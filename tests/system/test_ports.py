"""A controller FMU from another tool, with other port names (In1, In2, In3 -> Out1) or FMI 3.0, runs where a
project FMU runs: the scenario key `ports` (and check-controller's --ports) maps the interface's x, f, f_ref, u
to the FMU's own names. The test FMUs are the project's native PIDC with its variables renamed in the
modelDescription (the binary works by value reference), so the rows must equal the original's bit for bit."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

import usmforce
from conftest import FMU_DIR, native_fmu_path
from usmforce.cli import main
from usmforce.errors import ScenarioError
from usmforce.fmi.fmu import FmuError
from usmforce.experiments.scenario import from_dict

RENAMED = {"x": "In1", "f": "In2", "f_ref": "In3", "u": "Out1"}


def renamed_fmu(tmp_path, names=RENAMED, units=None):
    """The native PIDC FMU with its interface variables renamed (and units replaced: name -> unit)."""
    dst = tmp_path / "Foreign.fmu"
    with zipfile.ZipFile(native_fmu_path("PIDC")) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for role, own in names.items():
                    text = text.replace(f'name="{role}"', f'name="{own}"')
                for unit in set((units or {}).values()):   # declared, as FMI requires (1 mm = 0.001 m)
                    text = text.replace("<UnitDefinitions>", f'<UnitDefinitions>\n\t\t<Unit name="{unit}">'
                                        f'<BaseUnit m="1" factor="0.001"/></Unit>', 1)
                for own, unit in (units or {}).items():
                    head, sep, tail = text.partition(f'name="{own}"')
                    close = tail.index("</ScalarVariable>")
                    tail = tail[:close].replace('unit="m"', f'unit="{unit}"') + tail[close:]
                    text = head + sep + tail
                data = text.encode()
            zo.writestr(item, data)
    return dst


def run(fmu, **more):
    return usmforce.simulate("paper/base", set={"controller_fmu": str(fmu), **more}, stop_time=2.0, flavour="native")


def test_a_renamed_controller_runs_under_its_own_names_bit_for_bit(tmp_path):
    ref = run(native_fmu_path("PIDC"))
    got = run(renamed_fmu(tmp_path), ports=RENAMED)
    assert got.names == ref.names and np.array_equal(got.data, ref.data)


def test_without_the_mapping_the_missing_names_are_named_with_the_way_out(tmp_path):
    with pytest.raises(FmuError, match="missing input 'x' \\[m\\]; .* \\(an FMU's own names are mapped with the scenario "
                                       "key ports, check-controller --ports\\)"):
        run(renamed_fmu(tmp_path))


def test_a_port_in_other_units_is_refused_not_converted(tmp_path):
    fmu = renamed_fmu(tmp_path, units={"In1": "mm"})
    with pytest.raises(FmuError, match="'In1' \\(the interface's x\\) has unit 'mm', must be 'm' \\(values are not "
                                       "converted"):
        run(fmu, ports=RENAMED)


@pytest.mark.parametrize("ports, needle", [
    ({"y": "In1"}, "key 'ports': 'y' is not a variable of the controller interface"),
    ({"x": "In1", "f": "In1"}, "key 'ports': 'In1' stands for two interface variables"),
    ({"x": 3}, "key 'ports.x': expected the FMU's variable name, got 3"),
])
def test_a_wrong_mapping_is_refused_naming_the_key(tmp_path, ports, needle):
    with pytest.raises(ScenarioError, match=needle):
        from_dict({"controller_fmu": str(tmp_path / "A.fmu"), "ports": ports}, "s.toml")


def test_a_mapping_without_a_controller_fmu_is_refused():
    with pytest.raises(ScenarioError, match="key 'ports' names a controller FMU's own variables: set controller_fmu"):
        from_dict({"ports": {"x": "In1"}}, "s.toml")


def test_an_fmi3_controller_runs_where_an_fmi2_one_does_bit_for_bit():
    ref = run(native_fmu_path("PIDC"))
    got = run(FMU_DIR / "fmi3" / "PIDC.fmu")
    assert np.array_equal(got.data, ref.data)


def test_check_controller_takes_the_mapping_and_reports_it(tmp_path, capsys):
    fmu = renamed_fmu(tmp_path)
    assert main(["check-controller", str(fmu), "--ports", "x=In1", "f=In2", "f_ref=In3", "u=Out1"]) == 0
    out = capsys.readouterr().out
    assert "[info] ports: x = In1, f = In2, f_ref = In3, u = Out1" in out and "verdict: PASS" in out
    assert main(["check-controller", str(fmu), "--ports", "x:In1"]) == 2
    assert "--ports 'x:In1': write ROLE=NAME" in capsys.readouterr().err
