"""Property-based (hypothesis): the plant core and every controller core in controller_fmu.LAWS, driven
by random bounded inputs, give finite, bounded outputs.

Plant: after every 1 ms step the states are finite, the contact force is never pulling (f_true >= 0),
the sensor never reads beyond its span, the hysteresis state stays in [-1, 1] and the LuGre bristle
deflection within F_s / sigma_0 (both are bounds of the continuous models that the exact-flow update
keeps), and the position stays inside the stage travel - or the step raises DivergenceError,
the only exception allowed, and only when the position or force really left its range.
Controllers: |u| <= u_max and finite, whatever the (bounded) measurements do.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from usmforce.controllers import LAWS
from usmforce.plant import stage

H = 1e-3
SETTINGS = settings(max_examples=100, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

drives = st.lists(st.floats(-10.0, 10.0, allow_nan=False), min_size=1, max_size=200)


@SETTINGS
@given(u=drives,
       layers=st.integers(1, 3),
       m=st.floats(0.03, 0.1), c=st.floats(0.5, 8.0), seed=st.integers(0, 2**31 - 1),
       x0=st.floats(-2e-3, 2e-3))
@example(u=[-10.0] * 200, layers=1, m=0.05, c=6.0, seed=0, x0=0.0)   # retracts beyond the travel
@example(u=[10.0] * 200, layers=1, m=0.03, c=0.5, seed=1, x0=2e-3)   # hard push into the membrane
def test_plant_core_outputs_are_finite_and_bounded(u, layers, m, c, seed, x0):
    p = dict(stage.membrane(layers), m=m, c=c, seed=seed, x0=x0, sigma_1=2.0 * math.sqrt(stage.SIGMA_0 * m))
    plant = stage.USMStage(p)
    P = plant.p
    z_max = P["F_s"] / P["sigma_0"] * (1.0 + 1e-9)
    for k, uk in enumerate(u):
        try:
            plant.step(k * H, H, uk)
        except stage.DivergenceError as exc:
            assert "diverged: " in str(exc)
            assert not (P["x_min"] <= plant.x <= P["x_max"]) or plant.f_true > P["f_range"]
            return
        for v in (plant.x, plant.v, plant.z, plant.w, plant.x_meas, plant.f_meas, plant.f_true, plant.v_true):
            assert math.isfinite(v)
        assert plant.f_true >= 0.0
        assert abs(plant.f_meas) <= P["f_range"]
        assert abs(plant.w) <= 1.0 and abs(plant.z) <= z_max
        assert P["x_min"] <= plant.x_true <= P["x_max"]


@pytest.mark.parametrize("law", sorted(LAWS))
def test_controller_core_output_is_finite_and_within_u_max(law):
    cls = LAWS[law]

    @SETTINGS
    @given(samples=st.lists(st.tuples(st.floats(-5e-3, 5e-3), st.floats(-1.0, 14.7), st.floats(0.0, 1.0)),
                            min_size=1, max_size=80),
           u_max=st.floats(0.1, 10.0))
    def check(samples, u_max):
        ctl = cls({"u_max": u_max})
        for x, f, f_ref in samples:
            u = ctl.step(H, x, f, f_ref)
            assert math.isfinite(u)
            assert abs(u) <= u_max

    check()
