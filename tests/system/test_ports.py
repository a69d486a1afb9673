"""A controller FMU from another tool, with other port names (In1, In2, In3 -> Out1) or FMI 3.0, runs where a
project FMU runs: the scenario key `ports` (and check-controller's --ports) maps the interface's x, f, f_ref, u
to the FMU's own names. The test FMUs are the project's native PIDC with its variables renamed in the
modelDescription (the binary works by value reference), so the rows must equal the original's bit for bit."""
from __future__ import annotations

import re
import subprocess
import sys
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


#: an FMI BaseUnit per unit the tests declare (FMI requires each declared unit in UnitDefinitions)
BASE_UNITS = {"mm": 'm="1" factor="0.001"', "mN": 'kg="1" m="1" s="-2" factor="0.001"',
              "mV": 'kg="1" m="2" s="-3" A="-1" factor="0.001"'}


def renamed_fmu(tmp_path, names=RENAMED, units=None, source=None):
    """The native PIDC FMU (or `source`, FMI 2.0 or 3.0) with its interface variables renamed, and their units
    replaced (own name -> unit, each declared with its BaseUnit)."""
    dst = tmp_path / "Foreign.fmu"
    with zipfile.ZipFile(source or native_fmu_path("PIDC")) as zi, \
            zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for role, own in names.items():
                    text = text.replace(f'name="{role}"', f'name="{own}"')
                for unit in sorted(set((units or {}).values()) & set(BASE_UNITS)):   # m, N, V: declared already
                    text = text.replace("<UnitDefinitions>", f'<UnitDefinitions>\n\t\t<Unit name="{unit}">'
                                        f'<BaseUnit {BASE_UNITS[unit]}/></Unit>', 1)
                for own, unit in (units or {}).items():   # the variable's own unit attribute, the first after its name
                    head, sep, tail = text.partition(f'name="{own}"')
                    tail = re.sub(r'unit="[^"]*"', f'unit="{unit}"', tail, count=1)
                    text = head + sep + tail
                data = text.encode()
            zo.writestr(item, data)
    return dst


def run(fmu, **more):
    return usmforce.simulate("paper/base", changes={"controller_fmu": str(fmu), **more}, stop_time=2.0, flavour="native")


def test_a_renamed_controller_runs_under_its_own_names_bit_for_bit(tmp_path):
    ref = run(native_fmu_path("PIDC"))
    got = run(renamed_fmu(tmp_path), ports=RENAMED)
    assert got.names == ref.names and np.array_equal(got.data, ref.data)


def test_without_the_mapping_the_missing_names_are_named_with_the_way_out(tmp_path):
    with pytest.raises(FmuError, match="missing input 'x' \\[m\\]; .* \\(an FMU's own names are mapped with the scenario "
                                       "key ports, check-controller --ports\\)"):
        run(renamed_fmu(tmp_path))


FPI_GAINS = ("K_P", "K_I", "u_max")


def fpi_run(fmu, ports=None, gains=None, flavour="native"):
    """The paper's base loop for 2 s with the FPI law as a controller FMU (`fmu`, under `ports`), its gains
    `gains` (default: the FMU's own)."""
    more = {"controller_fmu": str(fmu), **({"ports": ports} if ports else {}),
            **{f"controller.{k}": v for k, v in (gains or {}).items()}}
    return usmforce.simulate("paper/base", changes=more, stop_time=2.0, flavour=flavour)


def fpi_defaults():
    from usmforce.controllers import fpi
    return {v.name: v.start for v in fpi.PARAMETERS}


@pytest.mark.parametrize("fmi", ["native", "fmi3"])
@pytest.mark.parametrize("out_unit", ["V", "mV"])
def test_a_simulink_style_controller_in_mm_and_mn_runs_converted(tmp_path, fmi, out_unit):
    """FPI as a tool would export it: In1 [mm], In2 and In3 [mN], Out1 [V] or [mV]. With its gains in those units
    (V/mN = V/N / 1000; in mV/mN the numbers of V/N, u_max in mV) it is the same controller, so the loop gives
    the SI FPI's rows: to rounding (1000 is not a power of two), not bit for bit. Without the conversion
    the gains would be off by 1000 and the rows far apart (checked)."""
    p = fpi_defaults()
    gains = ({"K_P": p["K_P"] / 1e3, "K_I": p["K_I"] / 1e3, "u_max": p["u_max"]} if out_unit == "V" else
             {"K_P": p["K_P"], "K_I": p["K_I"], "u_max": p["u_max"] * 1e3})
    source = FMU_DIR / fmi / "FPI.fmu"
    ref = fpi_run(source, gains=p)
    fmu = renamed_fmu(tmp_path, units={"In1": "mm", "In2": "mN", "In3": "mN", "Out1": out_unit}, source=source)
    got = fpi_run(fmu, ports=RENAMED, gains=gains)
    assert got.names == ref.names
    f_ref = np.abs(ref.data).max(axis=0)
    assert np.all(np.abs(got.data - ref.data) <= 1e-9 * f_ref + 1e-15), np.abs(got.data - ref.data).max(axis=0)
    if out_unit == "V":   # the same numbers as SI gains: a controller 1000 times too weak (mV: the conversions
        unconverted = fpi_run(source, gains=gains)   # in and out cancel; the V case tells them apart)
        assert np.abs(unconverted.data - ref.data).max() > 1e3 * np.abs(got.data - ref.data).max()


PYTHONFMU_CONTROLLER = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    """FPI's law (controller_fmu/fpi.py) in a tool's names, force in mN and position in mm, declaring no units
    (pythonfmu 0.7 cannot): gains in V/mN and V/(mN s)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.In1 = self.In2 = self.In3 = self.Out1 = 0.0
        self.Gain, self.IGain, self.Limit, self.I = {kp}, {ki}, {u_max}, 0.0
        for name in ("In1", "In2", "In3"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.register_variable(Real("Out1", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        for name in ("Gain", "IGain", "Limit"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def do_step(self, t, h):
        e = self.In3 - self.In2
        u = self.Gain * e + self.IGain * self.I
        if abs(u) <= self.Limit or e * u < 0.0:
            self.I += h * e
        self.Out1 = max(-self.Limit, min(self.Limit, u))
        return True
'''


def test_a_pythonfmu_controller_without_units_runs_with_the_units_the_mapping_names(tmp_path):
    """A pythonfmu controller in mm and mN declares no units: the mapping names them ("In2 [mN]"), and the loop is
    then the same as with a build of the same source in N (SI gains), to rounding. A mapped port with no unit
    either way is refused, naming the way out."""
    p = fpi_defaults()
    builds = {}
    for folder, scale in (("si", 1.0), ("milli", 1e-3)):   # two names: pythonfmu keeps one module per name
        name = f"Simulink_{folder}"
        (tmp_path / f"{name}.py").write_text(PYTHONFMU_CONTROLLER.format(name=name, kp=p["K_P"] * scale,
                                                                        ki=p["K_I"] * scale, u_max=p["u_max"]))
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", f"{name}.py", "-d", str(tmp_path)],
                       check=True, capture_output=True, cwd=tmp_path)
        builds[folder] = tmp_path / f"{name}.fmu"
    si = {"x": "In1 [m]", "f": "In2 [N]", "f_ref": "In3 [N]", "u": "Out1 [V]"}
    milli = {"x": "In1 [mm]", "f": "In2 [mN]", "f_ref": "In3 [mN]", "u": "Out1 [V]"}
    ref = fpi_run(builds["si"], ports=si)
    got = fpi_run(builds["milli"], ports=milli)
    assert np.all(np.abs(got.data - ref.data) <= 1e-9 * np.abs(ref.data).max(axis=0) + 1e-15)
    fpi = fpi_run(native_fmu_path("FPI"), gains=p)     # and it is FPI's law: the native FPI's rows, to rounding
    assert np.all(np.abs(ref.data - fpi.data) <= 1e-9 * np.abs(fpi.data).max(axis=0) + 1e-15)
    with pytest.raises(FmuError, match="'Out1' \\(the interface's u\\) declares no unit: name it in the mapping, "
                                       "e.g. u = \"Out1 \\[V\\]\""):
        fpi_run(builds["milli"], ports=dict(milli, u="Out1"))


def test_a_unit_that_is_not_the_quantitys_or_disagrees_with_the_mapping_is_refused(tmp_path):
    fmu = renamed_fmu(tmp_path, units={"In1": "mN"}, source=native_fmu_path("FPI"))   # a force unit on x
    with pytest.raises(FmuError, match="'In1' \\(the interface's x\\): unit 'mN' is defined in the FMU as .* not as m"):
        fpi_run(fmu, ports=RENAMED)
    fmu = renamed_fmu(tmp_path, units={"In2": "mN"}, source=native_fmu_path("FPI"))
    with pytest.raises(FmuError, match="'In2' \\(the interface's f\\) is declared in 'mN', the mapping says 'N'"):
        fpi_run(fmu, ports=dict(RENAMED, f="In2 [N]"))


@pytest.mark.parametrize("ports, needle", [
    ({"y": "In1"}, "key 'ports': 'y' is not a variable of the controller interface"),
    ({"x": "In1", "f": "In1"}, "key 'ports': 'In1' stands for two interface variables"),
    ({"x": 3}, "key 'ports.x': expected the FMU's variable name, optionally with its unit in brackets"),
    ({"x": "In1 []"}, "key 'ports.x': expected the FMU's variable name"),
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
    assert "[info] ports: x = In1 [m], f = In2 [N], f_ref = In3 [N], u = Out1 [V]" in out and "verdict: PASS" in out
    assert main(["check-controller", str(fmu), "--ports", "x:In1"]) == 2
    assert "--ports 'x:In1': write ROLE=NAME" in capsys.readouterr().err


def test_check_controller_passes_a_controller_in_mm_and_mn_and_reports_the_conversion(tmp_path, capsys):
    """FPI in a tool's names and units (its default gains then act on mN: the closed-loop check runs it as it is,
    with the standard scenario's gains untouched, so only the interface and the conversion are asserted)."""
    fmu = renamed_fmu(tmp_path, units={"In1": "mm", "In2": "mN", "In3": "mN", "Out1": "mV"},
                      source=native_fmu_path("FPI"))
    main(["check-controller", str(fmu), "--ports", "x=In1", "f=In2", "f_ref=In3", "u=Out1"])
    out = capsys.readouterr().out
    assert ("[info] ports: x = In1 [mm] (x 0.001 -> m), f = In2 [mN] (x 0.001 -> N), f_ref = In3 [mN] (x 0.001 -> N), "
            "u = Out1 [mV] (x 0.001 -> V)") in out, out
    assert "[ok] interface: inputs x, f, f_ref; output u: names, causality, type and units checked (converted to m, N, V)" \
        in out, out
