"""PIDC: position-based impedance control, the paper's baseline (44).

The target impedance (3) generates a position reference x_r from the measured force error
(e_p of (3) taken as x_r - x_d for the reference):
    m_i x_r'' + c_i x_r' + k_i (x_r - x_d) = -k_f e_f,       e_f = f - f_ref              (3)
and a PID tracks it, with e = x - x_r:
    u = -K_P e - K_I int e dt - K_D e'                                                   (44)
(44) prints K_p twice; the last gain is the derivative gain K_D. The gains are called K_P, K_I,
K_D (not k_i, which is the impedance stiffness). e' = v - x_r' uses the differentiator's
velocity estimate.

Static balance: at rest with e = 0 (integral action), x = x_r and (3) gives
k_i (x - x_d) = -k_f e_f: a force error unless k_i = 0 (Section III, (13)-(14)).

Discretisation: the reference model is integrated by the trapezoidal rule (Tustin) with e_f
held over the step: second order, A-stable, so every h > 0 gives a bounded reference. The PID
integral is forward Euler.

Initial conditions (bumpless): x_r(0) = x(0), x_r'(0) = 0, so e(0) = 0; the integral starts at
int e = -(k_n x(0) + f(0)) / (b_n K_I) so that u(0) equals the nominal static holding voltage
(k_n x + f)/b_n of model (2) (0 when K_I = 0).

Anti-windup: conditional integration of the PID integral and of each reference-model state
(the reference model integrates the force error when k_i = 0): while |u| > u_max a state's
update is discarded if its own effect on u points further into saturation.

Notation
| symbol   | code      | unit      | meaning                               |
|----------|-----------|-----------|---------------------------------------|
| x_r, v_r | x_r, v_r  | m, m/s    | impedance position reference (3)      |
| e        | e         | m         | x - x_r                               |
| K_P      | K_P       | V/m       | proportional gain (44)                |
| K_I      | K_I       | V/(m s)   | integral gain (44)                    |
| K_D      | K_D       | V s/m     | derivative gain (44)                  |
"""
from __future__ import annotations

from ..runtime.interface import PARAMETER, Var

from .common import DESIGN_ESTIMATE as _EST, PAPER_K_I, LawBase, check_common, common_parameters, law_tables, validator

NAME = "PIDC"

DESIGN_PARAMETERS, PARAMETERS, VARIABLES = law_tables(NAME, common_parameters(k_i=PAPER_K_I) + (
    Var("K_P", PARAMETER, "V/m", 2.0e4, "proportional gain K_P (44)", _EST, lo=0.0),
    Var("K_I", PARAMETER, "V/(m.s)", 2.0e5, "integral gain K_I (44)", _EST, lo=0.0),
    Var("K_D", PARAMETER, "V.s/m", 150.0, "derivative gain K_D (44) (printed K_p)",
        "estimate: 50 V s/m left the stiff default impedance oscillating on the nominal plant; 150 settles", lo=0.0),
))   # the design values; the tuned table (docs/tuning.md); with the inputs and output

validate = validator(PARAMETERS, check_common)


class PIDC(LawBase, name=NAME, validate=validate):
    def reset_states(self) -> None:
        self.x_r = self.v_r = self.I_e = 0.0
        self.e = self.e_f = 0.0

    def _reference_step(self, x_r: float, v_r: float, e_f: float, h: float):
        """Trapezoidal step of x_r' = v_r, v_r' = -K_i (x_r - x_d) - C_i v_r - K_f e_f."""
        imp = self.imp
        K_i, C_i = imp.K_i, imp.C_i
        y = x_r - imp.x_d
        w = -imp.K_f * e_f
        r0 = y + 0.5 * h * v_r
        r1 = -0.5 * h * K_i * y + (1.0 - 0.5 * h * C_i) * v_r + h * w
        det = 1.0 + 0.5 * h * C_i + 0.25 * h * h * K_i
        y1 = ((1.0 + 0.5 * h * C_i) * r0 + 0.5 * h * r1) / det
        v1 = (r1 - 0.5 * h * K_i * r0) / det
        return y1 + imp.x_d, v1                                   # (3)

    def control(self, h: float, x: float, v: float, f: float, f_ref: float):
        p = self.p
        if self._first:
            self.x_r, self.v_r = x, 0.0
            self.I_e = -(p["k_n"] * x + f) / (p["b_n"] * p["K_I"]) if p["K_I"] > 0.0 else 0.0
            self._first = False
        K_P, K_I, K_D = p["K_P"], p["K_I"], p["K_D"]
        e_f = f - f_ref                                           # (3)
        e = x - self.x_r
        u_un = -K_P * e - K_I * self.I_e - K_D * (v - self.v_r)   # (44)

        # the updates and their effects on u: du/dI_e = -K_I, du/dx_r = K_P, du/dv_r = K_D
        I_e = self.I_e + h * e
        x_r, v_r = self._reference_step(self.x_r, self.v_r, e_f, h)
        self.e, self.e_f = e, e_f
        return u_un, (("I_e", I_e, (-K_I * (I_e - self.I_e),)), ("x_r", x_r, (K_P * (x_r - self.x_r),)),
                      ("v_r", v_r, (K_D * (v_r - self.v_r),)))
