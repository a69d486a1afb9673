"""Tests of the FPI controller (from the usmforce template; adapt them to your law)."""
from __future__ import annotations

import sys

import pytest

from usmforce.controllers import LAWS
from usmforce.controllers.fpi import FPI


def test_registered():
    """Registration by naming convention gives the law what `usmforce build` and the suites use: the
    registry entry, a controller FMU slave of the same name with the module's table, and the interface
    every controller shares (inputs x, f, f_ref; output u)."""
    from usmforce.controllers import slaves
    from usmforce.controllers.common import io_variables
    module = sys.modules[FPI.__module__]
    slave = getattr(slaves, "FPI", None)
    assert LAWS.get("FPI") is FPI and FPI.NAME == "FPI"
    assert slave is not None and issubclass(slave, slaves.ControllerSlave) and slave.LAW is FPI
    assert slave.VARIABLES is module.VARIABLES
    assert [(v.name, v.causality) for v in module.VARIABLES[:4]] == [(v.name, v.causality) for v in io_variables()]
    assert set(module.validate({})) == {v.name for v in module.PARAMETERS}


def test_open_loop_pi_response_matches_the_closed_form():
    # a constant error e: u_k = K_P e + K_I e k h (forward-Euler integral), below saturation
    law, e, h = FPI({}), 0.001, 1e-3
    K_P, K_I = law.p["K_P"], law.p["K_I"]
    for k in range(200):
        assert law.step(h, 0.0, 0.1 - e, 0.1) == pytest.approx(K_P * e + K_I * e * k * h, rel=1e-12)


def test_output_saturates_and_the_integral_does_not_wind_up():
    law = FPI({})
    for _ in range(5000):
        u = law.step(1e-3, 0.0, 0.0, 1.0)  # an unreachable 1 N error
        assert abs(u) <= law.p["u_max"]
    frozen = law.I
    law.step(1e-3, 0.0, 0.0, 1.0)
    assert law.I == frozen
