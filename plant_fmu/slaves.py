"""Thin pythonfmu slaves of the plant and the force reference (no physics here)."""
from __future__ import annotations

from ..runtime.slave import TableSlave

from . import reference, stage


class USMPlant(TableSlave):
    """Ultrasonic-motor stage on a Hunt-Crossley membrane, with encoder and force sensor."""

    VARIABLES = stage.VARIABLES
    DESCRIPTION = ("USM stage (1) with LuGre friction, Bouc-Wen hysteresis and disturbance, touching a "
                   "Hunt-Crossley soft membrane (4); quantised encoder, noisy 16-bit force sensor")

    def make_core(self, params):
        return stage.USMStage(params)

    def step(self, t, h):
        self.core.step(t, h, self._value["u"])

    def publish(self):
        c, v = self.core, self._value
        v["x"], v["f"] = c.x_meas, c.f_meas
        v["x_true"], v["v_true"], v["f_true"] = c.x_true, c.v_true, c.f_true


class ForceReference(TableSlave):
    """Force reference: constant, step, ramp or periodic S-curve."""

    VARIABLES = reference.VARIABLES
    DESCRIPTION = "Force reference f_ref: constant, step, ramp or periodic quintic S-curve"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._t = 0.0  # time the output belongs to; setup_experiment sets the start time

    def make_core(self, params):
        return reference.ForceReference(params)

    def setup_experiment(self, start_time, stop_time, tolerance):
        super().setup_experiment(start_time, stop_time, tolerance)
        self._t = start_time

    def step(self, t, h):
        self._t = t + h

    def publish(self):
        self._value["f_ref"] = self.core.value(self._t)
