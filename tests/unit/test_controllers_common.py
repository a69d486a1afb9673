"""Shared controller parts against analytic results."""
import cmath
import math

import pytest
from hypothesis import given, strategies as st

from usmforce.controllers.common import Differentiator, first_order_step, project, saturate, sig, sign

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@given(finite, st.floats(min_value=0.05, max_value=3.0))
def test_sig_is_odd_power(x, p):
    assert sig(x, p) == pytest.approx(math.copysign(abs(x) ** p, x) if x else 0.0)
    assert sig(-x, p) == -sig(x, p)
    assert sign(x) * abs(x) ** p == pytest.approx(sig(x, p))


@given(finite, st.floats(min_value=1e-3, max_value=100.0))
def test_saturate_and_project(u, lim):
    y = saturate(u, lim)
    assert abs(y) <= lim
    assert y == u or abs(y) == lim
    k = project(u, -lim, 2 * lim)
    assert -lim <= k <= 2 * lim


def test_first_order_step_exact():
    a, w, y0, h = 37.0, 2.5, -0.3, 0.013
    exact = w / a + (y0 - w / a) * math.exp(-a * h)
    assert first_order_step(y0, a, w, h) == pytest.approx(exact, rel=1e-14)
    assert first_order_step(y0, 0.0, w, h) == pytest.approx(y0 + w * h, rel=1e-14)


def run_diff(omega, h, x_of_t, T):
    d = Differentiator(omega)
    n = int(round(T / h))
    d.reset(x_of_t(0.0))
    out = []
    for k in range(1, n + 1):
        d.update(x_of_t(k * h), h)
        out.append((k * h, d.x_hat, d.v_hat, d.a_hat))
    return out


def test_differentiator_ramp_exact_after_transient():
    # a ramp is reproduced exactly by a first-order hold, and the observer is type 3
    s = 3e-3
    out = run_diff(1000.0, 1e-3, lambda t: 1e-4 + s * t, 0.05)
    t, xh, vh, ah = out[-1]
    assert vh == pytest.approx(s, rel=1e-9)
    assert xh == pytest.approx(1e-4 + s * t, rel=1e-9)
    assert abs(ah) < 1e-9


def test_differentiator_parabola_acceleration():
    acc = 0.04
    out = run_diff(1000.0, 1e-4, lambda t: 0.5 * acc * t * t, 0.05)
    t, xh, vh, ah = out[-1]
    # FOH of a parabola: a piecewise-linear input whose mean curvature is acc; error O(h)
    assert ah == pytest.approx(acc, rel=1e-2)
    assert vh == pytest.approx(acc * t, rel=1e-2)


@pytest.mark.parametrize("w_over", [0.3, 1.0])
def test_differentiator_frequency_response(w_over):
    omega, h = 300.0, 1e-4
    w = w_over * omega
    out = run_diff(omega, h, lambda t: math.sin(w * t), 0.5)
    # analytic: vh/x = s(3 W^2 s + W^3)/(s + W)^3, ah/x = s^2 W^3/(s + W)^3
    s = 1j * w
    Gv = s * (3 * omega**2 * s + omega**3) / (s + omega) ** 3
    Ga = s * s * omega**3 / (s + omega) ** 3
    tail = out[len(out) // 2:]
    v_pred = [abs(Gv) * math.sin(w * t + cmath.phase(Gv)) for t, _, _, _ in tail]
    a_pred = [abs(Ga) * math.sin(w * t + cmath.phase(Ga)) for t, _, _, _ in tail]
    ev = max(abs(p - o[2]) for p, o in zip(v_pred, tail))
    ea = max(abs(p - o[3]) for p, o in zip(a_pred, tail))
    # the first-order-hold input differs from the sinusoid by O((w h)^2) = 1e-3 relative
    assert ev < 1e-3 * abs(Gv)
    assert ea < 1e-3 * abs(Ga)


def test_differentiator_stable_for_any_step():
    for h in (1e-3, 0.1, 10.0):
        out = run_diff(1000.0, h, lambda t: 1e-3 * math.sin(t), 50 * h)
        assert all(math.isfinite(q) and abs(q) < 1.0 for _, x, v, a in out for q in (x, v, a))
