"""Inside the FMUs, through FMPy: an invalid parameter value and a non-finite input are refused with
a logged reason; the refused value is not stored.

Limit of pythonfmu 0.7.0, asserted here so that a pythonfmu that lifts it makes this test fail and
docs/errors.md gets updated: FMI 2.0 wants fmi2Error (3) for an invalid value, but pythonfmu turns
every Python exception raised in a slave into fmi2Fatal (4). The FMU's reason is logged first, with
status error, through the FMI logger; the master then reports it and makes no further FMI call on
that instance (FMI 2.0 section 2.1.3 allows none after fmi2Fatal).
"""
from __future__ import annotations

import math
import re

import pytest
from fmpy.fmi2 import fmi2Real

from conftest import fmu_path
from usmforce.fmi.fmu import FmuError, FmuInstance

FATAL = 4          # what pythonfmu 0.7.0 returns; FMI 2.0 would want fmi2Error = 3
H = 1e-3


def raw_set(inst: FmuInstance, name: str, value: float) -> int:
    """fmi2SetReal straight through ctypes: the FMU's own status, no wrapper in between."""
    return inst._set_real(inst._c, inst.real_refs([name]), 1, (fmi2Real * 1)(value))


def raw_get(inst: FmuInstance, name: str) -> float:
    buf = (fmi2Real * 1)()
    assert inst._get_real(inst._c, inst.real_refs([name]), 1, buf) == 0
    return buf[0]


BAD_PARAMETERS = [
    ("USMPlant", "m", -1.0, "m = -1.0 kg is outside its admissible range (0, inf)"),
    ("USMPlant", "n", 0.5, "n = 0.5 is outside its admissible range [1, inf)"),
    ("USMPlant", "h_max", 0.01, "h_max = 0.01 s is outside its admissible range (0, 0.001]"),
    ("USMPlant", "x_max", math.nan, "x_max = nan is not finite"),
    ("BCITSMC", "rho", 1.5, "rho = 1.5 is outside its admissible range (0, 1)"),
    ("ITSMC", "rho", 1.0, "rho = 1.0 is outside its admissible range (0, 1)"),
    ("PIDC", "K_D", -50.0, "K_D = -50.0 V.s/m is outside its admissible range [0, inf)"),
    ("SMCC", "u_max", math.inf, "u_max = inf is not finite"),
]


@pytest.mark.parametrize("model,name,value,reason", BAD_PARAMETERS, ids=[f"{b[0]}.{b[1]}" for b in BAD_PARAMETERS])
def test_invalid_parameter_is_refused_with_a_logged_reason(model, name, value, reason):
    inst = FmuInstance(fmu_path(model), "dut")
    try:
        start = raw_get(inst, name)
        status = raw_set(inst, name, value)
        assert status == FATAL          # pythonfmu 0.7.0: fatal, not fmi2Error (see module docstring)
        assert inst.messages[0] == ("error", f"dut: invalid parameter: {reason}")
        assert raw_get(inst, name) == start   # not stored (a call after fatal: pythonfmu still answers)
    finally:
        inst.fatal = True               # as the master marks it: no fmi2FreeInstance after fmi2Fatal
        inst.free()


def test_the_wrapper_reports_the_fmus_reason():
    with pytest.raises(FmuError, match=r"FMU 'dut' \(BCITSMC.fmu\): setting rho = 1.5 failed; FMU says: "
                                       r"dut: invalid parameter: rho = 1.5 is outside its admissible range \(0, 1\)"):
        with FmuInstance(fmu_path("BCITSMC"), "dut") as inst:
            inst.set({"rho": 1.5})
    assert inst.fatal and inst._tmp is None


@pytest.mark.parametrize("params,reason", [
    ({"F_s": 0.01}, "F_s = 0.01 N must be >= F_c = 0.15 N (static friction at least Coulomb)"),
    ({"x0": 0.02}, "x0 = 0.02 m is outside the stage travel [-0.0095, 0.0095] m"),
    ({"x_min": 0.001, "x_max": -0.001}, "stage travel: x_min = 0.001 m must be < x_max = -0.001 m"),
], ids=["friction", "x0_outside_travel", "travel_reversed"])
def test_inconsistent_parameters_are_refused_at_initialisation(params, reason):
    with FmuInstance(fmu_path("USMPlant"), "dut") as inst:
        inst.set(params)                # each value alone is admissible
        with pytest.raises(FmuError, match=re.escape("fmi2ExitInitializationMode failed at t = 0 s; FMU says: "
                                                     f"dut: invalid parameters: {reason}")):
            inst.initialize(0.0)
        assert inst.fatal


@pytest.mark.parametrize("model,name,value", [
    ("USMPlant", "u", math.inf), ("USMPlant", "u", math.nan),
    ("BCITSMC", "f", math.nan), ("BCITSMC", "x", -math.inf), ("PIDC", "f_ref", math.inf),
], ids=["plant.u=inf", "plant.u=nan", "BCITSMC.f=nan", "BCITSMC.x=-inf", "PIDC.f_ref=inf"])
def test_non_finite_input_is_refused_and_not_propagated(model, name, value):
    inst = FmuInstance(fmu_path(model), "dut")
    try:
        inst.initialize(0.0)
        finite = 0.3 if name == "u" else 0.07
        assert raw_set(inst, name, finite) == 0
        inst.do_step(0.0, H)
        assert raw_set(inst, name, value) == FATAL
        assert inst.messages[-2] == ("error", f"dut: input {name} = {value!r} is not finite; refused "
                                              "(last finite value kept)")
        assert raw_get(inst, name) == finite          # the refused value never reached the model
        out = [v.name for v in inst.md.modelVariables if v.causality == "output"]
        assert all(math.isfinite(raw_get(inst, o)) for o in out)
    finally:
        inst.fatal = True
        inst.free()
