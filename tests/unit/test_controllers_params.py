"""Parameter tables, validation and the per-step contract of the paper's four laws (and the
contract every registered law, e.g. the FPI baseline, must meet)."""
import importlib
import math

import pytest
from hypothesis import given, settings, strategies as st

from usmforce.controllers import LAWS
from usmforce.controllers import bcitsmc, itsmc, pidc, smcc
from usmforce.runtime.interface import INPUT, OUTPUT, PARAMETER, ParameterError

MODULES = {"BCITSMC": bcitsmc, "ITSMC": itsmc, "SMCC": smcc, "PIDC": pidc}
COMMON = ("m_n", "c_n", "k_n", "b_n", "m_i", "c_i", "k_i", "k_f", "x_d", "u_max", "omega_d")


@pytest.mark.parametrize("name", list(LAWS))
def test_every_registered_law_has_the_interface_and_documented_parameters(name):
    mod = importlib.import_module(LAWS[name].__module__)
    assert mod.NAME == name and LAWS[name] is getattr(mod, name)
    for v in mod.PARAMETERS:
        assert v.causality == PARAMETER and v.unit and v.description and v.source, v.name
        assert v.check(v.start) is None, v.name
    io = {v.name: (v.causality, v.unit) for v in mod.VARIABLES if v.causality != PARAMETER}
    assert io == {"x": (INPUT, "m"), "f": (INPUT, "N"), "f_ref": (INPUT, "N"), "u": (OUTPUT, "V")}
    assert "u_max" in [v.name for v in mod.PARAMETERS]


@pytest.mark.parametrize("name", list(MODULES))
def test_tables_have_units_sources_and_common_names(name):
    mod = MODULES[name]
    assert mod.NAME == name and LAWS[name] is getattr(mod, name)
    names = [v.name for v in mod.PARAMETERS]
    assert len(names) == len(set(names))
    assert set(COMMON) <= set(names)
    for v in mod.PARAMETERS:
        assert v.causality == PARAMETER and v.unit and v.description and v.source, v.name
        assert v.check(v.start) is None, v.name              # start values admissible
    io = {v.name: v.causality for v in mod.VARIABLES if v.causality != PARAMETER}
    assert io == {"x": INPUT, "f": INPUT, "f_ref": INPUT, "u": OUTPUT}
    assert "k_i" in names and not ({"K_i", "k_I"} & set(names) - {"k_i"})


def test_paper_k_i_defaults():
    k_i = {n: {v.name: v.start for v in m.PARAMETERS}["k_i"] for n, m in MODULES.items()}
    assert k_i == {"BCITSMC": 0.0, "ITSMC": 0.0, "SMCC": 3947.61, "PIDC": 3947.61}   # Table II


@pytest.mark.parametrize("name,bad,param", [
    ("BCITSMC", {"rho": 1.5}, "rho"), ("ITSMC", {"rho": 1.0}, "rho"),
    ("BCITSMC", {"k_1": -0.01}, "k_1"), ("ITSMC", {"k_2": 0.0}, "k_2"),
    ("BCITSMC", {"K_s_min": 2.0, "K_s_max": 1.0, "K_s0": 1.5}, "K_s_min"),
    ("ITSMC", {"K_s_min": 0.2, "K_s_max": 0.1, "K_s0": 0.15}, "K_s_max"),
    ("BCITSMC", {"K_s0": 100.0}, "K_s0"),
    ("BCITSMC", {"xi_1": float("nan")}, "xi_1"), ("SMCC", {"alpha": float("inf")}, "alpha"),
    ("PIDC", {"K_P": -1.0}, "K_P"), ("PIDC", {"m_i": 0.0}, "m_i"), ("SMCC", {"c_i": -5.0}, "c_i"),
    ("PIDC", {"u_max": 0.0}, "u_max"), ("ITSMC", {"omega_d": -1.0}, "omega_d"),
    ("SMCC", {"k_d": 1.0}, "k_d"),                           # unknown name
])
def test_bad_parameters_raise_naming_the_parameter(name, bad, param):
    with pytest.raises(ParameterError, match=param):
        LAWS[name](bad)


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("h", [0.0, -1e-3, float("nan")])
def test_bad_step_rejected(name, h):
    with pytest.raises(ValueError, match="h"):
        LAWS[name]({}).step(h, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", list(MODULES))
def test_derived_gains(name):
    c = LAWS[name]({"c_i": 120.0, "m_i": 2.0, "k_i": 100.0})
    if name in ("BCITSMC", "ITSMC"):
        assert c.B_i == 60.0                                 # (18) requires B_i = C_i = c_i/m_i
    if name == "SMCC":
        assert c.k_p == 50.0 and c.k_v == 60.0 - c.p["alpha"]


samples = st.tuples(st.floats(-1e-2, 1e-2), st.floats(-20.0, 20.0), st.floats(-20.0, 20.0),
                    st.sampled_from([1e-4, 1e-3, 1e-2, 0.5]))


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(list(LAWS)), st.floats(0.01, 20.0), st.lists(samples, min_size=1, max_size=60))
def test_output_always_finite_and_within_limit(name, u_max, seq):
    c = LAWS[name]({"u_max": u_max})
    for x, f, f_ref, h in seq:
        u = c.step(h, x, f, f_ref)
        assert math.isfinite(u) and abs(u) <= u_max
