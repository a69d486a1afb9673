"""ITSMC: integral terminal sliding mode impedance control, the paper's baseline (46) with the
adaptive law (41).

Impedance errors, auxiliary variable and filter as in BCITSMC (controller_fmu.common):
    de_l = K_f e_f + K_i e_p - B_i e_l,  B_i = C_i = c_i/m_i,  z = de_p + e_l            (18), (42)
    sigma = k_1 (z - z(0)) + int (z + k_2 sig(z)^rho) dt                                   (19)
Control law (46), x_d'' = 0:
    u = (1/b)[c_n v + k_n x + f - K_s^ sign(sigma)] + (m_n/b)(-Lambda de_p - de_l)
        - m_n/(b k_1) [z + k_2 sig(z)^rho]                                                (46)
Adaptive law (41) (it is the ITSMC reaching-law adaptation: with (46) on model (2),
sigma' = -(k_1/m_n)(K_s^ sign(sigma) + f_t) - k_1 Lambda de_p, and V = sigma^2/2 + K~^2/(2 gamma)
gives V' <= 0 for K_s > |f_t| (Lambda = 0) with the update below):
    K_s^' = Proj_[K_s_min, K_s_max]( gamma k_1/m_n |sigma| )                               (41)
The printed (41) reads gamma/m_n |sigma|; the factor k_1 is kept so that gamma has the same
meaning (Lyapunov weight 1/(2 gamma)) as in BCITSMC's (33). Here K_s bounds |f_t| itself [N].

The term Lambda de_p of (46) is not defined in the paper and does not follow from (19): on
the manifold it acts as extra velocity damping (a disturbance of the reaching law of size
m_n Lambda |de_p|). `Lambda` is kept as a parameter with design value 0 (the robust-tuned default is 5.5 1/s), 0 being the exact
reaching law derived from (19).

rho: admissible (0, 1) for the reason given in controller_fmu.bcitsmc and docs/controllers.md.

Initial conditions: sigma(0) = 0 (z(0) subtracted), e_l(0) = 0, K_s^(0) = K_s0, differentiator
(x(0), v0, 0). Anti-windup: conditional integration of the sigma integral; K_s^ frozen while
the unsaturated u exceeds u_max.

Notation
| symbol    | code     | unit            | meaning                                   |
|-----------|----------|-----------------|-------------------------------------------|
| z         | z        | m/s             | auxiliary variable (18)                   |
| sigma     | sigma    | m               | integral terminal sliding function (19)   |
| k_1       | k_1      | s               | (19)                                      |
| k_2       | k_2      | (m/s)^(1-rho)   | (19)                                      |
| rho       | rho      | 1               | (19), in (0, 1)                           |
| Lambda    | Lambda   | 1/s             | velocity term of (46)                     |
| K_s^      | K_s_hat  | N               | adaptive switching gain (41)              |
| gamma     | gamma    | N kg/(m s^2)    | adaptation gain (41)                      |
"""
from __future__ import annotations

from ..runtime.interface import PARAMETER, Var

from .common import (SlidingLaw, adaptive_gain_parameters, check_adaptive_bounds, check_common,
                     common_parameters, law_tables, sign, sliding_parameters, validator)

NAME = "ITSMC"

DESIGN_PARAMETERS, PARAMETERS, VARIABLES = law_tables(NAME, common_parameters(
    k_i=(0.0, "paper: k_i = 0 for ITSMC (Table II)"),
) + sliding_parameters() + (
    Var("Lambda", PARAMETER, "1/s", 0.0, "velocity gain Lambda of (46); 0 = exact reaching law of (19)",
        "estimate: not defined by the paper (docs/controllers.md)", lo=0.0),
) + adaptive_gain_parameters("N", "(41)", gamma=100.0, K_s0=0.02, K_s_max=(
    0.3, "estimate: static friction 0.2 N + hysteresis 0.02 N + disturbance 0.01 N, with margin")))
# the design values; the tuned table (docs/tuning.md); with the inputs and output

validate = validator(PARAMETERS, check_common, check_adaptive_bounds)


class ITSMC(SlidingLaw, name=NAME, validate=validate):
    """ITSMC core; the sliding function (19) (z0, I_s) and K_s^ (41) adapted by |sigma|: SlidingLaw."""

    ADAPTED_BY = "sigma"   # (41)

    def reset_signals(self) -> None:
        self.z = self.sigma = self.eps_bar = self.e_l = self.e_f = 0.0

    def control(self, h: float, x: float, v: float, f: float, f_ref: float):
        p = self.p
        imp = self.imp
        k_1, k_2 = p["k_1"], p["k_2"]
        m_n, b = p["m_n"], p["b_n"]

        e_p, e_f, de_l = imp.errors(x, f, f_ref)               # (3), (42)
        e_l = imp.e_l
        z, sz, sigma = self.sliding(v, e_l)                     # (18), (19)
        s_sw = sign(sigma)
        u_rest = ((p["c_n"] * v + p["k_n"] * x + f) / b + m_n / b * (-p["Lambda"] * v - de_l)
                  - m_n / (b * k_1) * (z + k_2 * sz))            # (46) without the switching term
        u_un = u_rest - self.K_s_hat * s_sw / b                  # (46)

        # sigma enters u only through -K_s^ sign(sigma)/b, so an increase of sigma pushes u down
        # (testing u itself would let sigma wind up while its sign is fixed)
        update = self.sliding_update(h, z, sz)
        imp.advance(e_p, e_f, h)                                 # (42)

        self.z, self.sigma, self.e_l, self.e_f = z, sigma, e_l, e_f
        self.eps_bar = imp.eps_bar(e_p, v, self.diff.a_hat, e_f)  # (17)
        return u_un, (update,)
