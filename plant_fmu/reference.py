"""Force reference generator (pure core): constant, step, ramp, periodic S-curve.

The paper (section V) tracks "periodic S-curves" of 0.1 N amplitude at 0.25, 0.5 and 1 Hz but
gives no formula. Estimate (docs/parameter-sources.md): period T = 1/frequency, from t_start:

    phase tau = ((t - t_start) mod T) / T
    [0, 1/4)   rise   preload + amplitude s(4 tau)          s(q) = 10 q^3 - 15 q^4 + 6 q^5
    [1/4, 1/2) hold   preload + amplitude
    [1/2, 3/4) fall   preload + amplitude (1 - s(4 tau - 2))
    [3/4, 1)   hold   preload

The quintic smoothstep s has zero first and second derivatives at both ends, so the reference
is C2 (its jerk is bounded). Before t_start every shape holds the preload.

| code      | unit | meaning                                                         |
|-----------|------|-----------------------------------------------------------------|
| shape     | 1    | 0 constant (preload), 1 step, 2 ramp, 3 S-curve                 |
| frequency | Hz   | S-curve repetition rate; ramp: reaches the amplitude in 1/frequency |
| amplitude | N    | height above the preload                                        |
| preload   | N    | base force                                                      |
| t_start   | s    | start of the shape                                              |
"""
from __future__ import annotations

import math

from ..runtime.interface import INTEGER, OUTPUT, PARAMETER, Var, check_values

from .stage import PRELOAD

SHAPES = {"constant": 0, "step": 1, "ramp": 2, "scurve": 3}

PARAMETERS = (
    Var("shape", PARAMETER, "1", SHAPES["scurve"], "0 constant, 1 step, 2 ramp, 3 S-curve",
        "paper section V: periodic S-curves", lo=0, hi=3, type=INTEGER),
    Var("frequency", PARAMETER, "Hz", 0.5, "S-curve frequency (ramp: 1/rise time)",
        "paper section V: 0.25, 0.5 and 1 Hz", lo=0.0, lo_open=True),
    Var("amplitude", PARAMETER, "N", 0.1, "height above the preload",
        "paper section V: 0.1 N"),
    Var("preload", PARAMETER, "N", PRELOAD, "base force",
        "estimate (docs/parameter-sources.md): about 0.05 N keeps the tool in contact"),
    Var("t_start", PARAMETER, "s", 0.0, "start of the shape", "choice", lo=0.0),
)

OUTPUTS = (
    Var("f_ref", OUTPUT, "N", PRELOAD, "force reference"),
)

VARIABLES = PARAMETERS + OUTPUTS


def smoothstep(q: float) -> float:
    """Quintic smoothstep on [0, 1], clamped outside."""
    if q <= 0.0:
        return 0.0
    if q >= 1.0:
        return 1.0
    return q * q * q * (10.0 + q * (-15.0 + 6.0 * q))


class ForceReference:
    def __init__(self, params: dict):
        p = check_values(PARAMETERS, params)
        self.shape = p["shape"]
        self.period = 1.0 / p["frequency"]
        self.amplitude, self.preload, self.t_start = p["amplitude"], p["preload"], p["t_start"]

    def value(self, t: float) -> float:
        s = t - self.t_start
        if s < 0.0 or self.shape == 0:
            return self.preload
        if self.shape == 1:
            return self.preload + self.amplitude
        if self.shape == 2:
            return self.preload + self.amplitude * min(1.0, s / self.period)
        tau = math.fmod(s, self.period) / self.period
        if tau < 0.25:
            q = smoothstep(4.0 * tau)
        elif tau < 0.5:
            q = 1.0
        elif tau < 0.75:
            q = 1.0 - smoothstep(4.0 * tau - 2.0)
        else:
            q = 0.0
        return self.preload + self.amplitude * q
