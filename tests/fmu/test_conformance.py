"""FMI 2.0 conformance of every built FMU, against the standard's own rules (issue 13):

- generationDateAndTime has the form the FMI 2.0 standard prescribes (section 2.2.1:
  "YYYY-MM-DDThh:mm:ssZ", UTC);
- the outputs read in Initialization Mode are the outputs after fmi2ExitInitializationMode at
  t0, before any doStep (the sensor model applied once), and both equal the pure core's values
  for the same parameters (a second implementation: the core without FMI);
- outputs are declared initial="calculated" (no start value to be taken for the t0 output) and
  listed as InitialUnknowns, as FMI 2.0 section 2.2.8 requires for calculated outputs.
"""
from __future__ import annotations

import datetime
import re
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from conftest import FMU_DIR, fmu_path
from usmforce.controllers import LAWS
from usmforce.plant import reference, stage
from usmforce.fmi.fmu import safe_extract

ALL = sorted(p.stem for p in FMU_DIR.glob("*.fmu")) or ["USMPlant"]
# FMI 2.0 section 2.2.1, attribute generationDateAndTime
FMI2_DATE = re.compile(r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z")


def _root(model: str) -> ET.Element:
    with zipfile.ZipFile(fmu_path(model)) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize("model", ALL)
def test_generation_date_and_time_has_the_fmi2_form(model):
    stamp = _root(model).get("generationDateAndTime")
    assert stamp is not None and FMI2_DATE.fullmatch(stamp), f"{model}: generationDateAndTime={stamp!r}"
    when = datetime.datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=datetime.timezone.utc)
    # a real date, and not in the future of this test (the FMU was built before it ran)
    assert when <= datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(seconds=5)


@pytest.mark.parametrize("model", ALL)
def test_outputs_are_calculated_initial_unknowns_without_start(model):
    root = _root(model)
    variables = list(root.find("ModelVariables"))
    outputs = {str(i + 1): sv for i, sv in enumerate(variables) if sv.get("causality") == "output"}
    assert outputs
    for sv in outputs.values():
        assert sv.get("initial") == "calculated", sv.get("name")
        assert sv[0].get("start") is None, f"{sv.get('name')}: a calculated variable must not have a start value"
    init = root.find("ModelStructure/InitialUnknowns")
    assert init is not None and sorted(u.get("index") for u in init) == sorted(outputs)


def _table(model: str):
    from usmforce.controllers import slaves as controller_slaves
    from usmforce.plant import slaves as plant_slaves
    return getattr(plant_slaves, model, None) or getattr(controller_slaves, model)


@pytest.mark.parametrize("model", ALL)
def test_start_values_in_the_model_description_are_the_tables_values_exactly(model):
    """A host that sets every start value from the XML must not change a parameter in its last bit."""
    table = {v.name: v for v in _table(model).VARIABLES}
    seen = 0
    for sv in _root(model).find("ModelVariables"):
        start = sv[0].get("start")
        if start is not None:
            assert float(start) == table[sv.get("name")].start, sv.get("name")
            seen += 1
    assert seen == sum(v.causality != "output" for v in table.values())


# ---- outputs in Initialization Mode and right after it -----------------------------------------
class Raw:
    """One FMU through FMPy's FMU2Slave, state by state (no helper that hides the FMI calls)."""

    def __init__(self, model: str, where):
        safe_extract(fmu_path(model), where)
        self.md = read_model_description(str(where / "modelDescription.xml"))
        self.vr = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(where),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="init")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, values: dict):
        for name, value in values.items():
            v = self.vr[name]
            if v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            else:
                self.fmu.setReal([v.valueReference], [float(value)])

    def get(self, names) -> list:
        return self.fmu.getReal([self.vr[n].valueReference for n in names])

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


PLANT_OUT = ("x", "f", "x_true", "v_true", "f_true")


def _plant_core(params) -> list:
    core = stage.USMStage(params)
    return [core.x_meas, core.f_meas, core.x_true, core.v_true, core.f_true]


@pytest.mark.parametrize("params", [{}, {"seed": 7, "f_noise": 3e-3, "adc_bits": 12, "x0": stage.X0_PRELOAD + 2.3e-6}],
                         ids=["defaults", "changed"])
def test_plant_outputs_in_initialization_mode_equal_those_after_it(tmp_path, params):
    fmu = Raw("USMPlant", tmp_path)
    try:
        fmu.set(params)
        fmu.fmu.enterInitializationMode()
        in_init = fmu.get(PLANT_OUT)
        fmu.fmu.exitInitializationMode()
        after = fmu.get(PLANT_OUT)
    finally:
        fmu.close()
    expected = _plant_core(params)
    assert in_init == after == expected  # bit for bit, and = the core without FMI
    # the measured values really are the sensor models' (quantised, noisy), not the true ones
    assert in_init[0] != in_init[2] and in_init[1] != in_init[4]


def test_plant_parameter_set_in_initialization_mode_after_a_read_is_seen(tmp_path):
    """A host may read outputs, set a parameter, read again, all in Initialization Mode."""
    fmu = Raw("USMPlant", tmp_path)
    try:
        fmu.fmu.enterInitializationMode()
        first = fmu.get(PLANT_OUT)
        fmu.set({"seed": 3})
        second = fmu.get(PLANT_OUT)
        fmu.fmu.exitInitializationMode()
        after = fmu.get(PLANT_OUT)
        # and the run goes on exactly as the core's with that seed
        fmu.fmu.setReal([fmu.vr["u"].valueReference], [0.7])
        fmu.fmu.doStep(0.0, 1e-3)
        stepped = fmu.get(PLANT_OUT)
    finally:
        fmu.close()
    assert first == _plant_core({})
    assert second == after == _plant_core({"seed": 3}) != first
    core = stage.USMStage({"seed": 3})
    core.step(0.0, 1e-3, 0.7)
    assert stepped == [core.x_meas, core.f_meas, core.x_true, core.v_true, core.f_true]


@pytest.mark.parametrize("params", [{}, {"preload": 0.07, "shape": 1, "t_start": 0.0}, {"t_start": 0.5, "preload": 0.02}])
def test_reference_output_in_initialization_mode_equals_the_one_after_it(tmp_path, params):
    fmu = Raw("ForceReference", tmp_path)
    try:
        fmu.set(params)
        fmu.fmu.enterInitializationMode()
        in_init = fmu.get(["f_ref"])
        fmu.fmu.exitInitializationMode()
        after = fmu.get(["f_ref"])
    finally:
        fmu.close()
    assert in_init == after == [reference.ForceReference(params).value(0.0)]


@pytest.mark.parametrize("law", sorted(LAWS))
def test_controller_output_in_initialization_mode_equals_the_one_after_it(tmp_path, law):
    """u before the first step is the controllers' initial command, 0 V (the master's u_-1 in Jacobi
    mode), whatever the inputs hold: the same in Initialization Mode and after it."""
    if not (FMU_DIR / f"{law}.fmu").is_file():
        pytest.skip(f"{law}.fmu not built")
    fmu = Raw(law, tmp_path)
    try:
        fmu.fmu.enterInitializationMode()
        fmu.fmu.setReal([fmu.vr[n].valueReference for n in ("x", "f", "f_ref")], [stage.X0_PRELOAD, 0.05, 0.06])
        in_init = fmu.get(["u"])
        fmu.fmu.exitInitializationMode()
        after = fmu.get(["u"])
    finally:
        fmu.close()
    assert in_init == after == [0.0]
