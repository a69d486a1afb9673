"""FPI: a plain PI force loop, the project's sanity baseline (not in the paper).

Written from the usmforce controller template (`usmforce new-controller FPI`), as a user would
write their own controller: the interface of every controller FMU (inputs x [m], f [N], f_ref
[N]; output u [V]), no impedance model, no plant model, no position feedback. It answers one
question for the comparison suites: what do the paper's robust impedance laws buy over the
simplest force controller on this plant? (docs/own-controller.md discusses the answer.)

    e = f_ref - f                                  force error [N]
    u = K_P e + K_I I,   I' = e                    |u| <= u_max

Sampling: step(h, x, f, f_ref) is called at t_k with the samples at t_k and returns u_k, held
over [t_k, t_k + h). The integral is advanced by forward Euler and frozen while the output is
saturated and the error would drive it further (conditional anti-windup); it starts at 0.

| symbol | code  | unit    | meaning                  |
|--------|-------|---------|--------------------------|
| K_P    | K_P   | V/N     | proportional gain        |
| K_I    | K_I   | V/(N s) | integral gain            |
| I      | I     | N s     | integral of the error    |
"""
from __future__ import annotations

from ..runtime.interface import PARAMETER, Var

from .common import check_step, io_variables, saturate, tuned, validator

NAME = "FPI"

PARAMETERS = (
    Var("K_P", PARAMETER, "V/N", 30.0, "proportional gain",
        "estimate: in contact the stage is viscous-dominated, f/u ~ b k~_e / (c s) = 0.2 * 250 / 6 = 8.3 N/(V s); "
        "K_P = 30 V/N puts the loop crossover near 250 rad/s, a twelfth of the 1 ms Nyquist rate", lo=0.0),
    Var("K_I", PARAMETER, "V/(N.s)", 4000.0, "integral gain",
        "estimate: PI zero K_I/K_P = 133 rad/s, about half the crossover, to remove the friction and "
        "preload offsets within a few tens of ms", lo=0.0),
    Var("u_max", PARAMETER, "V", 10.0, "actuator limit |u| <= u_max",
        "datasheet: PI M-663 analog driver takes +/-10 V", lo=0.0, lo_open=True),
)

# the design values (kept for the analytic unit tests), then the gains tuned with the same
# optimiser and budget as every law (docs/tuning.md)
DESIGN_PARAMETERS = PARAMETERS
PARAMETERS = tuned(PARAMETERS, NAME)

VARIABLES = io_variables() + PARAMETERS

# search bounds for `usmforce tune FPI` (name, lo, hi, scale): a decade either side of the design values,
# K_P's upper bound widened by a decade after a first run ended there
TUNE_BOUNDS = (("K_P", 3.0, 3000.0, "log"), ("K_I", 400.0, 40000.0, "log"))  # K_P hi was 300: reached


# range-checked (no cross checks: they would follow, validator(PARAMETERS, check_a, ...), each naming its C twin)
validate = validator(PARAMETERS)


class FPI:
    NAME = NAME

    def __init__(self, params: dict):
        self.p = validate(params)
        self.I = 0.0
        self.u = 0.0

    def step(self, h: float, x: float, f: float, f_ref: float) -> float:
        check_step(h)
        p = self.p
        e = f_ref - f
        u_un = p["K_P"] * e + p["K_I"] * self.I
        if abs(u_un) <= p["u_max"] or e * u_un < 0.0:
            self.I += h * e
        self.u = saturate(u_un, p["u_max"])
        return self.u
