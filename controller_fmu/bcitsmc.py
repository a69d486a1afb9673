"""BCITSMC: integral backstepping impedance control with an integral terminal sliding function
(paper section IV, equations (16)-(43)).

Target impedance, general form (3) (k_i = 0 gives the paper's (15)):
    m_i dde_p + c_i de_p + k_i e_p = -k_f e_f,      e_p = x - x_d,  e_f = f - f_ref       (3)
Augmented impedance error and auxiliary variable:
    eps_bar = dde_p + C_i de_p + K_i e_p + K_f e_f                                       (17)
    de_l = K_f e_f + K_i e_p - B_i e_l,   z = de_p + e_l,   eps_bar = z' + C_i z          (18), (42)
(18) holds only with B_i = C_i, so B_i is set to C_i = c_i/m_i (not a free gain); k_i enters
through the filter input K_i e_p (the paper's (42) is the k_i = 0 case).
Integral terminal sliding function and the backstepping variables:
    sigma_1 = sigma = int (z + k_1 z' + k_2 sig(z)^rho) dt
            = k_1 (z - z(0)) + int (z + k_2 sig(z)^rho) dt                              (19)
    sigma_2 = sigma_1' = k_1 z' + z + k_2 sig(z)^rho,   z' = dde_p + de_l                (21), (22)
    chi_1 = int sigma_1 dt                                                              (23)
    phi = -xi_1 sigma_1 - lambda_1 chi_1                                                (26)
    eps = sigma_2 - phi,   chi_2 = int eps dt                                           (27)
Control law (43), with x_d'' = 0 and -K_f e_f + B_i e_l generalised to -de_l:
    u = (1/b)[c_n v + k_n x + f - int K_s^ sign(eps) dt] + (m_n/b)(-de_l)
        - m_n/(b k_1) [z + k_2 sig(z)^rho - phi + int (sigma_1 + xi_2 eps + lambda_2 chi_2) dt]   (43)
Adaptive gain (33) inside the projection (41):
    K_s^' = Proj_[K_s_min, K_s_max]( gamma k_1/m_n |eps| )                               (33), (41)
The printed (41) has gamma/m_n |sigma|; the Lyapunov derivative (39)-(40) cancels the K_s^ term
only with (33)'s gamma k_1/m_n |eps| (|sigma| is the ITSMC law (46)'s adaptation), so (33) is used.

Implementation notes
- v = de_p and a = dde_p come from the common `Differentiator` (bandwidth omega_d); the measured
  force f is used where (43) has f_e.
- chi_2 is computed without integrating the noisy eps: from eps = sigma_1' - phi and
  sigma_1(0) = 0, chi_2 = sigma_1 + int (xi_1 sigma_1 + lambda_1 chi_1) dt; likewise
  int xi_2 eps dt = xi_2 chi_2, so int (sigma_1 + xi_2 eps + lambda_2 chi_2) dt =
  chi_1 + xi_2 chi_2 + lambda_2 int chi_2 dt. eps itself (it needs a) enters only sign(eps) and |eps|.
- rho: (19)-(20) claim finite time for 1 < rho < 2; on the sliding manifold
  k_1 z' + z + k_2 sig(z)^rho = 0 the time (20) is finite and positive only for 0 < rho < 1 and
  for rho > 1 z decays only exponentially (rate 1/k_1) near zero. (43) contains sig(z)^rho but
  not its derivative, so 0 < rho < 1 is implementable without singularity: admissible (0, 1).
- Units: the Lyapunov functions (24), (30) add sigma_1^2 [m^2] and eps^2 [m^2/s^2], i.e. sigma_1
  carries an implicit weight of 1 s^-2 in (31) and in the integrand of (43). With that weight
  the gains have the units listed below.
- Initial conditions (bumpless: at t = 0 the law starts on the sliding manifold):
  sigma_1(0) = 0 (z(0) subtracted in (19)), chi_1 = chi_2 = int chi_2 = int K_s^ sign(eps) = 0,
  e_l(0) = 0, K_s^(0) = K_s0, differentiator (x(0), v0, 0) with v0 = 0 unless `reset(v0=...)`.
- Anti-windup: conditional integration of each integrator (sigma, chi_1, chi_2, int chi_2,
  int K_s^ sign(eps)), see controller_fmu.common; the adaptation K_s^ is frozen whenever the
  unsaturated u exceeds u_max.

Notation
| symbol        | code        | unit                 | meaning                                      |
|---------------|-------------|----------------------|----------------------------------------------|
| x, v, a       | x, v, a     | m, m/s, m/s^2        | measured position, estimated vel./accel.     |
| f, f_ref      | f, f_ref    | N                    | measured force, force reference              |
| e_p, e_f      | e_p, e_f    | m, N                 | position and force errors (3)                |
| e_l           | e_l         | m/s                  | filtered force error (42)                    |
| B_i = C_i     | B_i         | 1/s                  | filter pole, c_i/m_i (18)                    |
| z             | z           | m/s                  | auxiliary variable (18)                      |
| k_1           | k_1         | s                    | sliding function gain (19)                   |
| k_2           | k_2         | (m/s)^(1-rho)        | sliding function gain (19)                   |
| rho           | rho         | 1                    | sliding function exponent (19), in (0, 1)    |
| sigma_1       | sigma_1     | m                    | integral terminal sliding function (19)      |
| sigma_2       | sigma_2     | m/s                  | its derivative (22)                          |
| chi_1, chi_2  | chi_1, chi_2| m s, m               | integral errors (23), (27)                   |
| xi_1, xi_2    | xi_1, xi_2  | 1/s                  | backstepping gains (26), (43)                |
| lambda_1, lambda_2 | lambda_1, lambda_2 | 1/s^2 | integral gains (24), (30)                  |
| phi           | phi         | m/s                  | virtual control (26)                         |
| eps           | eps         | m/s                  | backstepping error (27)                      |
| K_s^          | K_s_hat     | N/s                  | adaptive bound of |f_t'| (33)                |
| gamma         | gamma       | N kg/(m s^2)         | adaptation gain (33)                         |
| eps_bar       | eps_bar     | m/s^2                | augmented impedance error (17)               |
"""
from __future__ import annotations

from ..runtime.interface import PARAMETER, Var

from .common import (DESIGN_ESTIMATE as _EST, SlidingLaw, adaptive_gain_parameters, check_adaptive_bounds,
                     check_common, common_parameters, law_tables, sign, sliding_parameters, validator)

NAME = "BCITSMC"

DESIGN_PARAMETERS, PARAMETERS, VARIABLES = law_tables(NAME, common_parameters(
    k_i=(0.0, "paper: k_i = 0 for BCITSMC (Table II, Remark 4); Table I also uses 3947.61"),
) + sliding_parameters() + (
    Var("xi_1", PARAMETER, "1/s", 100.0, "backstepping gain xi_1 (26)", _EST, lo=0.0, lo_open=True),
    Var("xi_2", PARAMETER, "1/s", 100.0, "backstepping gain xi_2 (43)", _EST, lo=0.0, lo_open=True),
    Var("lambda_1", PARAMETER, "1/s2", 2500.0, "integral gain lambda_1 (24), (26)", _EST, lo=0.0, lo_open=True),
    Var("lambda_2", PARAMETER, "1/s2", 2500.0, "integral gain lambda_2 (30), (43)", _EST, lo=0.0, lo_open=True),
) + adaptive_gain_parameters("N/s", "(33)", gamma=1000.0, K_s0=0.5,
                             K_s_max=(20.0, "estimate: |f_t'| of friction reversing 0.3 N within ~15 ms")))
# the design values; the tuned table (docs/tuning.md); with the inputs and output

validate = validator(PARAMETERS, check_common, check_adaptive_bounds)


class BCITSMC(SlidingLaw, name=NAME, validate=validate):
    """BCITSMC core: `step(h, x, f, f_ref) -> u`; internal signals exposed as attributes. The sliding
    function (19) (z0, I_s) and the adaptive gain K_s^ (33), (41) adapted by |eps|: SlidingLaw."""

    ADAPTED_BY = "eps"     # (33)

    def reset_signals(self) -> None:
        self.chi_1 = 0.0    # (23)
        self.J = 0.0        # int (xi_1 sigma_1 + lambda_1 chi_1) dt, gives chi_2
        self.X_2 = 0.0      # int chi_2 dt
        self.I_K = 0.0      # int K_s^ sign(eps) dt, (43)
        self.z = self.sigma_1 = self.sigma_2 = self.phi = self.eps = self.chi_2 = 0.0
        self.eps_bar = self.e_l = 0.0

    def control(self, h: float, x: float, v: float, f: float, f_ref: float):
        p = self.p
        a = self.diff.a_hat
        imp = self.imp
        k_1, k_2 = p["k_1"], p["k_2"]
        xi_1, xi_2, lambda_1, lambda_2 = p["xi_1"], p["xi_2"], p["lambda_1"], p["lambda_2"]
        m_n, b = p["m_n"], p["b_n"]

        e_p, e_f, de_l = imp.errors(x, f, f_ref)              # (3), (42)
        e_l = imp.e_l
        z, sz, sigma_1 = self.sliding(v, e_l)                  # (18), (19)
        sigma_2 = k_1 * (a + de_l) + z + k_2 * sz              # (21), (22)
        phi = -xi_1 * sigma_1 - lambda_1 * self.chi_1          # (26)
        eps = sigma_2 - phi                                    # (27)
        chi_2 = sigma_1 + self.J                               # chi_2 = int eps dt
        u_ff = (p["c_n"] * v + p["k_n"] * x + f) / b - m_n / b * de_l   # (43), first terms
        g = m_n / (b * k_1)
        u_un = u_ff - self.I_K / b - g * (z + k_2 * sz - phi + self.chi_1 + xi_2 * chi_2
                                          + lambda_2 * self.X_2)          # (43)

        # tentative integrator updates over [t_k, t_k + h); du/d(state) is negative for every one
        # of them (du/dI_K = -1/b, du/dI_s = -g (xi_1 + xi_2), du/dchi_1 = -g (lambda_1 + 1),
        # du/dJ = -g xi_2, du/dX_2 = -g lambda_2), so an update's effect on u has the sign of -(new - old)
        chi_1 = self.chi_1 + h * sigma_1
        J = self.J + h * (xi_1 * sigma_1 + lambda_1 * self.chi_1)
        X_2 = self.X_2 + h * chi_2
        I_K = self.I_K + h * self.K_s_hat * sign(eps)
        updates = (self.sliding_update(h, z, sz), ("chi_1", chi_1, (-(chi_1 - self.chi_1),)),
                   ("J", J, (-(J - self.J),)), ("X_2", X_2, (-(X_2 - self.X_2),)),
                   ("I_K", I_K, (-(I_K - self.I_K),)))
        imp.advance(e_p, e_f, h)                                # (42)

        self.z, self.sigma_1, self.sigma_2, self.phi, self.eps, self.chi_2 = z, sigma_1, sigma_2, phi, eps, chi_2
        self.eps_bar = imp.eps_bar(e_p, v, a, e_f)              # (17)
        self.e_l, self.e_f = e_l, e_f
        return u_un, updates
