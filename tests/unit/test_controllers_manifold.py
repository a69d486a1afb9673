"""The sliding manifold of (19): k_1 z' + z + k_2 sig(z)^rho = 0, integrated independently.

The paper claims finite-time convergence, bound (20), for 1 < rho < 2. Substituting
y = |z|^(1-rho) gives y' = -(1-rho)(y + k_2)/k_1, so (20) holds with equality for 0 < rho < 1,
and for rho > 1 z never reaches zero: near zero it decays like exp(-t/k_1).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from usmforce.controllers.bcitsmc import PARAMETERS as BC_PARAMETERS
from usmforce.controllers.bcitsmc import BCITSMC
from usmforce.controllers.itsmc import ITSMC
from usmforce.runtime.interface import ParameterError

K_1, K_2, Z0 = 0.01, 0.05, 2e-3


def rhs(rho):
    return lambda t, z: -(z + K_2 * np.sign(z) * np.abs(z) ** rho) / K_1


def bound_20(rho, z0=Z0):
    return K_1 / (1.0 - rho) * math.log((abs(z0) ** (1.0 - rho) + K_2) / K_2)  # (20)


def test_rho_below_one_reaches_zero_before_bound_20():
    rho = 0.5
    T_s = bound_20(rho)
    assert 0.0 < T_s < math.inf
    hit = lambda t, z: abs(z[0]) - 1e-12
    hit.terminal = True
    sol = solve_ivp(rhs(rho), (0.0, 2 * T_s), [Z0], events=hit, rtol=1e-12, atol=1e-16, max_step=T_s / 1000)
    assert sol.t_events[0].size == 1, "z did not reach |z| < 1e-12 within 2 T_s"
    t_hit = sol.t_events[0][0]
    assert t_hit <= T_s
    # (20) is exact for this ODE: the remaining time from 1e-12 to 0 is k_1/(1-rho) ln(1 + 1e-6/k_2)
    assert t_hit == pytest.approx(T_s, rel=1e-3)


def test_rho_above_one_only_exponential_no_finite_time():
    rho = 1.5
    # (20) gives a negative "time" for rho > 1: the bound is meaningless there
    assert bound_20(rho) < 0.0
    T = 40 * K_1
    sol = solve_ivp(rhs(rho), (0.0, T), [Z0], rtol=1e-12, atol=1e-30, dense_output=True)
    z_end = sol.sol(T)[0]
    assert z_end > 0.0                      # never reaches zero
    # near zero z + k_2 z^rho ~ z: decay rate -d ln z/dt -> 1/k_1
    t1, t2 = 30 * K_1, 40 * K_1
    rate = -(math.log(sol.sol(t2)[0]) - math.log(sol.sol(t1)[0])) / (t2 - t1)
    assert rate == pytest.approx(1.0 / K_1, rel=1e-3)
    # and z stays above the pure exponential's lower envelope z0 exp(-(1 + k_2 z0^(rho-1)) t / k_1)
    assert z_end >= Z0 * math.exp(-(1.0 + K_2 * Z0 ** (rho - 1.0)) * T / K_1)


@pytest.mark.parametrize("law", [BCITSMC, ITSMC])
def test_rho_range_is_open_unit_interval(law):
    spec = {v.name: v for v in BC_PARAMETERS}["rho"]
    assert (spec.lo, spec.hi, spec.lo_open, spec.hi_open) == (0.0, 1.0, True, True)
    law({"rho": 0.5})
    for bad in (0.0, 1.0, 1.5, -0.2):
        with pytest.raises(ParameterError, match="rho"):
            law({"rho": bad})
