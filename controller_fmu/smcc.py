"""SMCC: sliding-mode impedance control after Liaw & Shirinzadeh [25], the paper's baseline (45).

    u = (1/b)[c_n v + k_n x + f - k_s sigma - d sign(sigma)] + (m_n/b)(x_d'' - xi')       (45)
    sigma = de_p + xi,   xi' = -alpha xi + k_p e_p + k_v de_p + K_f e_f                  (45)

On model (2) this gives sigma' = -(k_s sigma + d sign(sigma) + f_t)/m_n, and on sigma = 0
(de_p = -xi, dde_p = -xi'):
    dde_p + (alpha + k_v) de_p + k_p e_p + K_f e_f = 0,
i.e. the target impedance (3) divided by m_i. So the impedance fixes k_p and k_v:
    k_p = K_i = k_i/m_i,   k_v = C_i - alpha = c_i/m_i - alpha,   (45)'s k_f = K_f = k_f/m_i,
and they are derived (attributes `k_p`, `k_v`), not free gains: otherwise SMCC would track an
impedance other than the one set by (m_i, c_i, k_i, k_f). The free gains are k_s, d, alpha.
x_d is constant, so x_d'' = 0.

Initial conditions: xi(0) = 0, differentiator (x(0), v0, 0). xi is updated by the exact ZOH
solution of its linear ODE. Anti-windup: conditional update of xi (it integrates the force error
when alpha is small).

Notation
| symbol | code   | unit         | meaning                                         |
|--------|--------|--------------|-------------------------------------------------|
| sigma  | sigma  | m/s          | sliding variable (45)                           |
| xi     | xi     | m/s          | impedance filter state (45)                     |
| alpha  | alpha  | 1/s          | filter pole (45)                                |
| k_p    | k_p    | 1/s^2        | = k_i/m_i (derived)                             |
| k_v    | k_v    | 1/s          | = c_i/m_i - alpha (derived)                     |
| k_s    | k_s    | N s/m        | linear sliding gain (45)                        |
| d      | d      | N            | switching gain (45), bound of |f_t|             |
"""
from __future__ import annotations

from ..runtime.interface import PARAMETER, Var

from .common import (DESIGN_ESTIMATE as _EST, PAPER_K_I, LawBase, check_common, common_parameters, first_order_step,
                     law_tables, sign, validator)

NAME = "SMCC"

DESIGN_PARAMETERS, PARAMETERS, VARIABLES = law_tables(NAME, common_parameters(k_i=PAPER_K_I) + (
    Var("k_s", PARAMETER, "N.s/m", 5.0, "linear sliding gain k_s (45); sigma decays at k_s/m_n", _EST, lo=0.0),
    Var("d", PARAMETER, "N", 0.02, "switching gain d (45)", _EST, lo=0.0),
    Var("alpha", PARAMETER, "1/s", 10.0, "pole alpha of the impedance filter xi (45); k_v = c_i/m_i - alpha",
        _EST, lo=0.0, lo_open=True),
))   # the design values; the tuned table (docs/tuning.md); with the inputs and output

validate = validator(PARAMETERS, check_common)


class SMCC(LawBase, name=NAME, validate=validate):
    def setup(self) -> None:
        self.k_p = self.imp.K_i                     # derived, see module docstring
        self.k_v = self.imp.C_i - self.p["alpha"]

    def reset_states(self) -> None:
        self.xi = 0.0
        self.sigma = self.e_f = 0.0

    def control(self, h: float, x: float, v: float, f: float, f_ref: float):
        p = self.p
        self._first = False
        m_n, b = p["m_n"], p["b_n"]
        alpha = p["alpha"]
        e_p = x - p["x_d"]                                        # (3)
        e_f = f - f_ref                                           # (3)
        sigma = v + self.xi                                       # (45)
        w = self.k_p * e_p + self.k_v * v + self.imp.K_f * e_f   # (45)
        dxi = -alpha * self.xi + w                                # (45)
        u_un = ((p["c_n"] * v + p["k_n"] * x + f - p["k_s"] * sigma - p["d"] * sign(sigma)) / b
                - m_n / b * dxi)                                  # (45)
        xi = first_order_step(self.xi, alpha, w, h)
        # the change of xi moves u through the linear terms (-k_s + m_n alpha) dxi / b and, in
        # direction, through -d sign(sigma): xi is updated only if neither deepens the saturation
        dxi_ = xi - self.xi
        self.sigma, self.e_f = sigma, e_f
        return u_un, (("xi", xi, ((-p["k_s"] + m_n * alpha) * dxi_ / b, -p["d"] * dxi_)),)
