"""The FMI 3.0 FMUs of the native models (fmus/fmi3/, ssp/fmi3/; docs/native.md "FMI 3.0") against
the FMI 2.0 native FMUs (fmus/native/, ssp/native/) and FMPy's FMI 3.0 validator.

- fmpy.validation.validate_fmu finds no problem in any FMI 3.0 FMU (the modelDescription and
  sources/buildDescription.xml against the FMI 3.0 schemas, the model structure, the units);
  fmpy.simulate_fmu runs each one and gives the rows of the FMI 2.0 FMU, bit for bit;
- each modelDescription has the FMI 2.0 one's variables (names, value references, descriptions,
  causality, variability, initial, units, start values), outputs and initial unknowns, and `time`;
- the project's master runs the paper loop of every law (one period of the 0.5 Hz S-curve, 2 s)
  on ssp/fmi3 with the rows of ssp/native, every output at every step as IEEE-754 bit patterns, in
  both master orders; the compiled loop refuses FMI 3.0 FMUs (the master falls back to its Python loop);
- the calls allowed in each state of FMI 3.0's co-simulation without event mode, the independent
  variable `time` (readable, not settable), the instantiation token and eventModeUsed refused;
- every binary (x86_64-linux, aarch64-linux, x86_64-windows) exports exactly the 75 functions of
  fmi3Functions.h; the DLLs import only system DLLs;
- a restored FMU state (get, serialise, deserialise into a fresh instance) continues bit for bit,
  and an FMI 2.0 FMU's state is refused; invalid values give the FMI 2.0 FMU's messages;
- the seven models' sources, compiled with FMI3_FUNCTION_PREFIX, define only model-prefixed names
  and link into one program;
- the x86_64-linux binaries in the C host tests/native/fmi3_host.c give the rows of the FMI 2.0
  FMUs in fmi_host.c (conftest.linux64_paper_loop: the 10 s paper loop, every law, both orders).
Elsewhere: the FMI 3.0 aarch64-linux binaries under qemu-user (test_aarch64.py) and the x86_64-windows
DLLs under Wine (test_win64.py) against the same rows; the reproducible build (tests/ux/test_reproducible_build.py);
FMPy's builder compiling sources/ from buildDescription.xml (test_source_build.py).
The FMUs are the checkout's build (`usmforce build`).
"""
from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from conftest import (FMI3_HEADERS, FMU_DIR, MODES, ROOT, SSP_DIR, compile_host, first_difference, laws, made_once,
                      paper_loop3_args, run_host, unzip)
from usmforce.cosim import native_loop
from usmforce.cosim.master import simulate
from usmforce.cosim.system import component_specs
from usmforce.fmi.fmu import FmuError, FmuInstance
from usmforce.ssp.read import SspFolder
from usmforce.builder import native as native_build

STEPS, H = 2000, 1e-3        # the master's loop: one 2 s period of the 0.5 Hz S-curve


def models() -> list[str]:
    return native_build.native_models()


def built(version: str, model: str) -> Path:
    path = FMU_DIR / version / f"{model}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} missing: run `usmforce build` (make test does)")
    return path


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).view(np.uint64)


def assert_bits_equal(what: str, names, expected, got) -> None:
    expected, got = np.asarray(expected, dtype=np.float64), np.asarray(got, dtype=np.float64)
    assert expected.shape == got.shape, f"{what}: {expected.shape} rows x columns, FMI 3.0 {got.shape}"
    diff = np.argwhere(_bits(expected) != _bits(got))
    if diff.size:
        k, j = diff[0]
        pytest.fail(f"{what}: {len(diff)} values differ; first at row {k}, {names[j]}: FMI 2.0 {expected[k, j]!r}, "
                    f"FMI 3.0 {got[k, j]!r}")


# ---- validation and the model description ------------------------------------------------------
@pytest.mark.parametrize("model", models())
def test_validates_and_simulates_like_the_fmi2_fmu(model):
    fmi3, fmi2 = built("fmi3", model), built("native", model)
    assert validate_fmu(str(fmi3)) == [], f"{fmi3.name}: fmpy's validation"
    runs = [simulate_fmu(str(f), fmi_type="CoSimulation", stop_time=0.2, output_interval=H, validate=True)
            for f in (fmi2, fmi3)]
    names = runs[0].dtype.names
    assert runs[1].dtype.names == names and len(names) > 1
    assert_bits_equal(f"{model}: fmpy.simulate_fmu", names, [list(r) for r in runs[0]], [list(r) for r in runs[1]])


@pytest.mark.parametrize("model", models())
def test_model_description_has_the_fmi2_interface(model):
    md2, md3 = (read_model_description(str(built(v, model))) for v in ("native", "fmi3"))
    assert md3.fmiVersion == "3.0" and md3.guid != md2.guid
    cs = md3.coSimulation
    assert (cs.modelIdentifier, cs.canGetAndSetFMUstate, cs.canSerializeFMUstate, cs.needsExecutionTool) == \
        (model, True, True, False)
    time, *variables = md3.modelVariables
    assert (time.name, time.causality, time.valueReference) == ("time", "independent", len(md2.modelVariables))
    kind = {"Real": "Float64", "Integer": "Int32"}
    key = ("name", "valueReference", "description", "causality", "variability", "initial", "unit", "start")
    assert [(kind[v.type],) + tuple(getattr(v, k) for k in key) for v in md2.modelVariables] == \
        [(v.type,) + tuple(getattr(v, k) for k in key) for v in variables]
    for group in ("outputs", "initialUnknowns"):
        as_vrs = [(u.variable.valueReference, None if u.dependencies is None else
                   [d.valueReference for d in u.dependencies], u.dependenciesKind)
                  for u in getattr(md2, group)]
        if group == "outputs":  # one that depends on inputs has no list in FMI 3.0 (model_description_fmi3)
            as_vrs = [(vr, None, None) if deps else (vr, deps, kind) for vr, deps, kind in as_vrs]
        assert as_vrs == [(u.variable.valueReference, None if u.dependencies is None else
                           [d.valueReference for d in u.dependencies], u.dependenciesKind)
                          for u in getattr(md3, group)], group
    exponents = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")
    units = [[(u.name, u.baseUnit and [getattr(u.baseUnit, e) for e in exponents]) for u in md.unitDefinitions]
             for md in (md2, md3)]
    assert units[0] == units[1] and units[0]


# ---- the master: ssp/fmi3 against ssp/native ------------------------------------------------------
def _specs(version: str, law: str):
    folder = SSP_DIR / version
    if not (folder / "resources" / "USMPlant.fmu").is_file():
        pytest.fail(f"{folder}: not built: run `usmforce build`")
    with SspFolder(folder) as ssp:
        return component_specs(ssp.ssd(law))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_the_master_runs_the_fmi3_system_equal_to_the_fmi2_one(law, mode, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.delenv(native_loop.ENV, raising=False)
    stop = STEPS * H
    fmi2 = simulate(_specs("native", law), stop, H, mode=mode)              # the compiled loop when it is built
    fmi3 = simulate(_specs("fmi3", law), stop, H, mode=mode)                # the Python loop (FMI 3.0)
    assert fmi3.names == fmi2.names and fmi2.data.shape == (STEPS + 1, len(fmi2.names))
    assert {"controller.u", "plant.x", "plant.f", "plant.f_true", "reference.f_ref"} <= set(fmi2.names)
    assert_bits_equal(f"{law} {mode}", fmi2.names, fmi2.data, fmi3.data)


def test_the_compiled_loop_refuses_fmi3_fmus(monkeypatch):
    monkeypatch.chdir(ROOT)
    native_loop.library(build=True)
    with pytest.raises(native_loop.LoopUnavailable,
                       match="loop='compiled' cannot run this system: reference: an FMI 3.0 FMU; the compiled loop "
                             "calls FMI 2.0's functions"):
        simulate(_specs("fmi3", laws()[0]), 0.01, H, loop="compiled")


# ---- FMU state and messages, through usmforce.fmi.fmu.FmuInstance on both versions -------------------
def _drive(inst: FmuInstance, model: str, k: int):
    """Inputs at step k: a drive for the plant, moving measurements and reference for a law."""
    md = inst.md
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    values = {"u": 2.0 * np.sin(0.01 * k), "x": 1e-4 * np.sin(0.02 * k), "f": 0.05 + 0.01 * np.cos(0.03 * k),
              "f_ref": 0.05}
    if inputs:
        inst.set_inputs(inputs, [values[n] for n in inputs])


def _outputs(inst: FmuInstance) -> list:
    return inst.get([v.name for v in inst.md.modelVariables if v.causality == "output"])


@pytest.mark.parametrize("model", models())
def test_a_restored_state_continues_bit_for_bit_and_a_fmi2_state_is_refused(model):
    with FmuInstance(built("fmi3", model), "dut") as a, FmuInstance(built("fmi3", model), "fresh") as b, \
            FmuInstance(built("native", model), "fmi2") as c:
        for inst in (a, b, c):
            inst.initialize(0.0, 1.0)
        for k in range(200):
            _drive(a, model, k)
            a.do_step(k * H, H)
        data = a._fmu.serializeFMUState(a._fmu.getFMUState())
        rows_a = []
        for k in range(200, 400):
            _drive(a, model, k)
            a.do_step(k * H, H)
            rows_a.append(_outputs(a))
        b._fmu.setFMUState(b._fmu.deserializeFMUState(data))
        rows_b = []
        for k in range(200, 400):
            _drive(b, model, k)
            b.do_step(k * H, H)
            rows_b.append(_outputs(b))
        assert_bits_equal(f"{model}: restored state", ["output"] * len(rows_a[0]), rows_a, rows_b)
        fmi2_state = c._fmu.serializeFMUState(c._fmu.getFMUState())
        with pytest.raises(Exception):
            b._fmu.deserializeFMUState(fmi2_state)
        assert b.messages[-1][1].startswith(f"fresh: fmi3DeserializeFMUState: the state is not one of this {model}")


def _below_the_first_bound(model: str):
    """(name, value) of the model's first parameter with a lower bound, below it."""
    from usmforce.builder.native_sources import specs
    spec = next(s for s in specs() if s.model == model)
    var = next(v for v in spec.variables if v.causality == "parameter" and v.lo is not None)
    return var.name, var.lo - 1.0 if var.type != "Integer" else int(var.lo) - 1


@pytest.mark.parametrize("model", models())
def test_invalid_values_and_calls_give_the_fmi2_fmus_messages(model):
    name, bad = _below_the_first_bound(model)
    said = {}
    for version in ("native", "fmi3"):
        with FmuInstance(built(version, model), "dut") as inst:
            with pytest.raises(FmuError):
                inst.set({name: bad})
            with pytest.raises(FmuError):
                inst.do_step(0.0, H)          # before initialisation
            inst.initialize(0.0)
            with pytest.raises(FmuError):
                inst.do_step(0.0, -H)
            with pytest.raises(FmuError):
                inst.do_step(0.5, H)          # not the last communication point
            said[version] = [m for s, m in inst.messages if s == "error"]
    assert len(said["fmi3"]) == 4 and said["fmi3"] == said["native"]
    assert said["fmi3"][0].startswith(f"dut: invalid parameter: {name} = ")


@pytest.mark.parametrize("model", ["USMPlant", "ForceReference", "PIDC"])
def test_communication_points_have_a_fixed_tolerance_and_time_advances(model):
    """Issue 33 (D10), in both FMI versions: the tolerance of a step's start is of the run's time scale, not of
    the new step (h = 1e10 s once stretched it to 10 s: a step at t = 5 s was accepted after the point
    0.002 s); a step that does not move the time (t + h == t; at a start time of 1e308 every step of 1 ms) is
    refused, where it used to be accepted with a time that never advanced. A start off by rounding is
    accepted, and a refused step changes nothing (the next one at the last point is accepted)."""
    jitter = H * (1 + 1e-15)                          # the rounding of a master computing t_k = k h
    runs = ((0.0, [(0.0, H, True), (jitter, H, True), (5.0, 1e10, False), (2 * H, 1e-30, False),
                   (2 * H, H, True)]),
            (1e308, [(1e308, H, False)]))
    said = {}
    for version in ("native", "fmi3"):
        said[version] = []
        for t0, steps in runs:
            with FmuInstance(built(version, model), "dut") as inst:
                inst.initialize(t0)
                for t, h, accepted in steps:
                    if accepted:
                        inst.do_step(t, h)
                    else:
                        with pytest.raises(FmuError):
                            inst.do_step(t, h)
                said[version] += [m for s, m in inst.messages if s == "error"]
    assert said["native"] == said["fmi3"] == [
        f"dut: doStep at t = 5.0 s: the last communication point is {jitter + H!r} s (a step starts where the last "
        f"one ended)",
        "dut: doStep at t = 0.002 s: communication step size 1e-30 s does not advance the time (t + h == t)",
        "dut: doStep at t = 1e+308 s: communication step size 0.001 s does not advance the time (t + h == t)"]


def _enter_init(inst: FmuInstance, version: str) -> None:
    """Initialization Mode at t0 = 0, without leaving it (FmuInstance.initialize does both)."""
    if version == "fmi3":
        inst._fmu.enterInitializationMode(startTime=0.0)
    else:
        inst._fmu.setupExperiment(startTime=0.0)
        inst._fmu.enterInitializationMode()


def _values_at(data: bytes, values: dict) -> int:
    """The offset of the value array in a serialised state: where every Real read (value reference -> value) is,
    8 bytes each at value reference x 8 (found from the values, not from the FMU's layout); exactly one."""
    top = 8 * (max(values) + 1)
    found = [o for o in range(80, len(data) - top + 1, 8)
             if all(data[o + 8 * vr:o + 8 * vr + 8] == struct.pack("=d", x) for vr, x in values.items())]
    assert len(found) == 1, found
    return found[0]


def _serialised(inst: FmuInstance) -> bytes:
    return bytes(inst._fmu.serializeFMUState(inst._fmu.getFMUState()))


def _refusal(inst: FmuInstance, data: bytes) -> list:
    n = len(inst.messages)
    with pytest.raises(Exception):
        inst._fmu.deserializeFMUState(data)
    return [m for s, m in inst.messages[n:] if s == "error"]


def _forged(data: bytes, off: int, x: float) -> bytes:
    return data[:off] + struct.pack("=d", x) + data[off + 8:]


@pytest.mark.parametrize("model", models())
def test_a_state_with_forged_outputs_is_refused_in_both_versions(model):
    """Issue 33 (D3): a serialised state whose outputs are not those its core gives was accepted (NaN outputs
    passed fmi2DeSerializeFMUstate and fmi2SetFMUstate, and the next fmi2GetReal/fmi3GetFloat64 gave NaN with
    OK). The base states are the FMU's own (Initialization Mode after the outputs were read, and Step Mode
    after 25 steps), so their outputs are what the core computes; each output forged to NaN and to the next
    double is refused, naming the output and the value the FMU has, in both FMI versions. The base itself is
    accepted."""
    md = read_model_description(str(built("native", model)))
    reals = [v for v in md.modelVariables if v.type == "Real"]
    outputs = [v for v in reals if v.causality == "output"]
    said = {}
    for version, fn in (("native", "fmi2DeSerializeFMUstate"), ("fmi3", "fmi3DeserializeFMUState")):
        for mode in ("init", "step"):
            with FmuInstance(built(version, model), "dut") as inst:
                if mode == "init":
                    _enter_init(inst, version)
                else:
                    inst.initialize(0.0)
                    for k in range(25):
                        _drive(inst, model, k)
                        inst.do_step(k * H, H)
                values = dict(zip([v.valueReference for v in reals], inst.get([v.name for v in reals])))
                data = _serialised(inst)
                inst._fmu.deserializeFMUState(data)   # the FMU's own state is accepted
                at = _values_at(data, values)
                got = []
                for v in outputs:
                    was = values[v.valueReference]
                    nearby = math.nextafter(was, math.inf)
                    for x in (math.nan, nearby):
                        got += _refusal(inst, _forged(data, at + 8 * v.valueReference, x))
                    if mode == "init":
                        wrong = f"is not the preview of its parameters, {was!r}"
                    elif v.name == "u":   # a controller's command: the step writes it, the law keeps it
                        wrong = None
                        expect_u = f"core: output u = {nearby!r} V is not the law's last command u = {was!r} V"
                    else:
                        wrong = f"is not the value its core gives, {was!r}"
                    assert got[-2:] == [f"dut: {fn}: invalid state: output {v.name} = nan is not finite",
                                        f"dut: {fn}: invalid state: " + (f"output {v.name} = {nearby!r} {wrong}"
                                                                          if wrong else expect_u)], got
                said[version, mode] = [m.split(": invalid state: ")[1] for m in got]
    assert said["native", "init"] == said["fmi3", "init"] and said["native", "step"] == said["fmi3", "step"]


@pytest.mark.parametrize("model", models())
def test_every_state_the_fmu_makes_is_accepted(model):
    """The other side of the output checks (issue 33): a state the FMU itself made, in every state an instance
    can be in, deserialises and sets, in both FMI versions; among them Initialization Mode after the
    outputs were read and then a parameter set (the outputs are read again; the state must say so), and
    the state after a failed step (h = inf: its outputs are the last step's)."""
    md = read_model_description(str(built("native", model)))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    param = next(v for v in md.modelVariables if v.causality == "parameter" and v.type == "Real")
    for version in ("native", "fmi3"):
        with FmuInstance(built(version, model), "dut") as inst:
            def accepted(where):
                data = _serialised(inst)
                try:
                    inst._fmu.setFMUState(inst._fmu.deserializeFMUState(data))
                except Exception:
                    pytest.fail(f"{version} {model}: its own state {where} is refused: {inst.messages[-1:]}")
                assert _serialised(inst) == data

            accepted("after instantiation")
            _enter_init(inst, version)
            accepted("in Initialization Mode")
            inst.get(outputs)
            accepted("after the preview")
            inst.set({param.name: float(param.start)})
            accepted("after a parameter set after the preview")
            inst._fmu.exitInitializationMode()
            accepted("after initialisation")
            for k in range(5):
                _drive(inst, model, k)
                inst.do_step(k * H, H)
            accepted("after 5 steps")
            with pytest.raises(FmuError):
                inst.do_step(5 * H, math.inf)
            accepted("after a failed step")
            inst._fmu.terminate()
            accepted("after terminate")
            inst._fmu.reset()
            accepted("after reset")


def test_the_plant_state_measured_force_is_checked_as_far_as_the_noise_allows():
    """Issue 33 (D3): the plant's measured force f is a converter value of the sensor chain's force plus a noise
    sample, which its state cannot draw again. Forged in both the output and the core (so that the two agree),
    a value off the converter's grid (the next double), beyond its range or -0.0 is refused; the next
    converter value (what another noise sample gives) is accepted, the limit of what the model defines.
    Without noise f is the converter's value of the force, computed again: the next converter value is
    refused too."""
    md = read_model_description(str(built("native", "USMPlant")))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    lsb = 2.0 * start["f_range"] / 2 ** int(start["adc_bits"])
    reals = [v for v in md.modelVariables if v.type == "Real"]
    f_vr = next(v.valueReference for v in reals if v.name == "f")
    for version in ("native", "fmi3"):
        for noise in (start["f_noise"], 0.0):
            with FmuInstance(built(version, "USMPlant"), "dut") as inst:
                inst.set({"f_noise": noise})
                inst.initialize(0.0)
                for k in range(25):
                    inst.set_inputs(["u"], [5.0])   # into contact: a force well above the noise
                    inst.do_step(k * H, H)
                values = dict(zip([v.valueReference for v in reals], inst.get([v.name for v in reals])))
                data = _serialised(inst)
                at = _values_at(data, values)
                f = values[f_vr]
                assert f > 10 * lsb, f
                core = [o for o in range(at + 8 * len(md.modelVariables), len(data) - 7, 8)
                        if data[o:o + 8] == struct.pack("=d", f)]
                assert len(core) == 1, core          # the core's f_meas

                def both(x):
                    return _forged(_forged(data, at + 8 * f_vr, x), core[0], x)

                step_up = (round(f / lsb) + 1) * lsb   # the next converter value, as the converter computes it
                for x in (math.nextafter(f, math.inf), 2.0 * start["f_range"], -0.0) + ((step_up,) if not noise else ()):
                    said = _refusal(inst, both(x))
                    assert len(said) == 1 and "core: its measured force f = " in said[0], said
                if noise:
                    inst._fmu.deserializeFMUState(both(step_up))   # another noise sample gives it


# ---- the FMI 3.0 state machine (co-simulation without event mode) --------------------------------------
def test_the_calls_allowed_in_each_state_and_the_independent_variable(tmp_path):
    """FMI 3.0 section 4.2's co-simulation states without event mode: each call outside its states
    is fmi3Error with the reason; `time` is readable, not settable; the instantiation arguments."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave
    fmu = built("fmi3", "PIDC")
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    said = []
    log = lambda env, status, category, message: said.append((status, message.decode()))   # noqa: E731
    where = extract(str(fmu), unzipdir=str(tmp_path / "PIDC"))
    slave = FMU3Slave(guid=md.guid, unzipDirectory=where, modelIdentifier="PIDC", instanceName="dut")

    def refused(call, *args) -> str:
        n = len(said)
        with pytest.raises(Exception):
            call(*args)
        assert len(said) == n + 1 and said[-1][0] == 3, said[n:]   # one message, status fmi3Error
        return said[-1][1]

    refused(slave.instantiate, False, False, True, False, log)     # eventModeUsed
    assert said[-1][1] == 'dut: PIDC has no event mode (hasEventMode="false"): instantiate with eventModeUsed = false'
    slave.instantiate(logMessage=log)
    assert refused(slave.getFloat64, [vr["u"]]) == "dut: fmi3GetFloat64 is not allowed in state Instantiated"
    assert refused(slave.exitInitializationMode) == "dut: fmi3ExitInitializationMode is not allowed in state Instantiated"
    assert refused(slave.doStep, 0.0, H).startswith("dut: doStep called before initialisation")
    assert refused(slave.setFloat64, [vr["time"]], [1.0]) == \
        "dut: fmi3SetFloat64: time is the independent variable: it cannot be set"
    assert refused(slave.setFloat64, [len(md.modelVariables)], [1.0]) == \
        f"dut: fmi3SetFloat64: no variable has value reference {len(md.modelVariables)}"
    assert refused(slave.enterStepMode).startswith("dut: fmi3EnterStepMode is not provided")
    slave.enterInitializationMode(startTime=0.5, stopTime=1.0)
    assert refused(slave.enterInitializationMode, None, 0.5) == \
        "dut: fmi3EnterInitializationMode is not allowed in state Initialization Mode"
    assert slave.getFloat64([vr["u"], vr["time"]]) == [0.0, 0.5]    # the preview, and the start time
    slave.exitInitializationMode()
    for k in range(3):
        assert slave.doStep(0.5 + k * H, H) == (False, False, False, 0.5 + (k + 1) * H)
    assert slave.getFloat64([vr["time"]]) == [0.5 + 3 * H]
    assert refused(slave.enterEventMode) == 'dut: fmi3EnterEventMode is not provided (hasEventMode="false": no Event Mode)'
    assert refused(slave.setFloat64, [vr["K_P"]], [1.0]) == \
        "dut: fmi3SetFloat64: parameter K_P is fixed: it can only be set before the end of initialisation"
    slave.terminate()
    assert refused(slave.doStep, 0.5 + 3 * H, H) == "dut: fmi3DoStep is not allowed in state Terminated"
    assert refused(slave.terminate) == "dut: fmi3Terminate is not allowed in state Terminated"
    assert slave.getFloat64([vr["time"]]) == [0.5 + 3 * H]
    slave.reset()
    assert refused(slave.getFloat64, [vr["u"]]) == "dut: fmi3GetFloat64 is not allowed in state Instantiated"
    slave.freeInstance()
    with pytest.raises(Exception):   # the instantiation token is the GUID
        FMU3Slave(guid="{wrong}", unzipDirectory=where, modelIdentifier="PIDC", instanceName="x").instantiate(logMessage=log)
    assert said[-1][1].startswith("x: wrong instantiation token {wrong} (this binary is ")
    assert all(status == 3 for status, _ in said), said


# ---- the binaries: every FMI 3.0 function, nothing else ------------------------------------------------
def fmi3_functions() -> set[str]:
    """The functions fmi3Functions.h declares (FMI 3.0: an FMU exports all of them)."""
    return set(re.findall(r"^FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", (FMI3_HEADERS / "fmi3Functions.h").read_text(), re.M))


def elf_exports(data: bytes) -> tuple[int, set[str]]:
    """(e_machine, the defined global functions of .dynsym) of a 64-bit little-endian ELF shared object."""
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1, "not a 64-bit little-endian ELF file"
    machine, = struct.unpack_from("<H", data, 18)
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    out = set()
    for _, kind, _, _, off, size, link, _, _, entsize in sections:
        if kind != 11:   # SHT_DYNSYM
            continue
        strtab = sections[link][4]
        for k in range(size // entsize):
            name, info, _, shndx, _, _ = struct.unpack_from("<IBBHQQ", data, off + k * entsize)
            if shndx and info >> 4 == 1 and info & 0xF == 2:   # defined, STB_GLOBAL, STT_FUNC
                out.add(data[strtab + name:data.index(b"\0", strtab + name)].decode())
    return machine, out


@pytest.mark.parametrize("model", models())
def test_every_binary_exports_exactly_the_fmi3_functions(model):
    want = fmi3_functions()
    assert len(want) == 75 and {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3SetTime"} <= want
    with zipfile.ZipFile(built("fmi3", model)) as zf:
        binaries = {n.split("/")[1]: zf.read(n) for n in zf.namelist() if n.startswith("binaries/")}
    assert "x86_64-linux" in binaries
    for platform, data in binaries.items():
        if platform.endswith("-linux"):
            machine, exported = elf_exports(data)
            assert machine == {"x86_64-linux": 62, "aarch64-linux": 183}[platform], (model, platform)   # EM_X86_64, EM_AARCH64
        else:
            from test_win64 import PE, SYSTEM_DLLS
            pe = PE(data)
            assert (platform, pe.machine, pe.timestamp) == ("x86_64-windows", 0x8664, 0), model
            assert set(pe.imported_dlls()) == SYSTEM_DLLS, (model, pe.imported_dlls())
            exported = set(pe.exported_names())
        assert exported == want, (model, platform, sorted(exported ^ want))


def test_the_sources_of_all_models_link_into_one_program_with_fmi3_function_prefix(tmp_path):
    """What a tool importing several FMI 3.0 source-code FMUs builds: each model's sources/ (as
    shipped) compiled with -DFMI3_FUNCTION_PREFIX=<MODEL>_ (fmi3Functions.h's mechanism) define no
    external name without the model's prefix (nm), and the seven models' objects link into one
    shared object without a duplicate (docs/native.md "Several models' sources in one program")."""
    cc = native_build.compiler()
    if cc is None or shutil.which("nm") is None:
        pytest.skip("a C compiler and nm (binutils) are needed")
    objs = []
    for model in models():
        src = unzip(built("fmi3", model), tmp_path / model) / "sources"
        mine = []
        for c in sorted(src.glob("*.c")):
            obj = tmp_path / f"{model}_{c.stem}.o"
            cmd = [cc, "-std=c99", "-O0", "-fPIC", "-Wall", "-Wextra", "-Werror",   # names only: no optimisation
                   f"-DFMI3_FUNCTION_PREFIX={model}_", "-I", str(src), "-c", "-o", str(obj), str(c)]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            assert proc.returncode == 0, " ".join(cmd) + "\n" + proc.stderr
            mine.append(str(obj))
        proc = subprocess.run(["nm", "-g", "--defined-only", "-P", *mine], capture_output=True, text=True)
        names = {ln.split()[0] for ln in proc.stdout.splitlines() if ln.strip() and not ln.endswith(":")}
        assert proc.returncode == 0 and f"{model}_fmi3DoStep" in names, proc.stderr
        assert sorted(n for n in names if not n.startswith(model + "_")) == [], model
        objs += mine
    proc = subprocess.run([cc, "-shared", "-Wl,-z,defs", "-o", str(tmp_path / "all.so"), *objs, "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# ---- the C host: the FMI 3.0 binaries of this platform give the linux64 reference rows ---------------------
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_the_paper_loop_in_the_fmi3_host_gives_the_fmi2_linux64_rows(law, mode, linux64_paper_loop, tmp_path,
                                                                      tmp_path_factory):
    """tests/native/fmi3_host.c (the FMI 3.0 twin of fmi_host.c) on the x86_64-linux binaries: the 10 s paper loop
    gives the rows of fmi_host on the FMI 2.0 linux64 binaries (conftest.linux64_paper_loop), bit for bit, in both
    master orders. The other platforms' FMI 3.0 binaries against the same rows: test_aarch64.py (qemu) and
    test_win64.py (Wine)."""
    host = made_once(tmp_path_factory, "fmi3_host-x86_64",
                     lambda exe: compile_host(native_build.compiler(), "fmi3_host", exe))
    args = paper_loop3_args(law, linux64_paper_loop.fmi3_dirs(), mode)
    rows = run_host([str(host), *args], tmp_path / "fmi3.csv")
    differs = first_difference(f"{law} {mode}: FMI 3.0 x86_64-linux against FMI 2.0 linux64",
                               linux64_paper_loop.rows(law, mode), rows, skip_header=True)
    assert differs is None, differs
