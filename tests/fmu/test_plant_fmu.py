"""USMPlant.fmu and ForceReference.fmu driven by FMPy, checked against analytic results and physics."""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import fmu_path, run_fmu
from usmforce.plant import stage
from usmforce.plant.reference import smoothstep
from usmforce.fmi.fmu import FmuError, FmuInstance

IDEAL = {"F_c": 0.0, "F_s": 0.0, "f_h_max": 0.0, "f_d_max": 0.0, "f_noise": 0.0,
         "x_resolution": 0.0, "adc_bits": 0, "tau_u": 0.0, "f_filter": 0.0,
         "x_min": -1.0, "x_max": 1.0}  # strokes longer than the M-663's 19 mm travel, on purpose
P = stage.validate({})  # nominal values


def linear_step_response(m, c, k, F, x0, t):
    """x(t) of m x'' + c x' + k x = F from rest at x0 (k > 0), closed form."""
    x_ss = F / k
    disc = cmath.sqrt(c * c - 4 * m * k)
    s1, s2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
    # x = x_ss + A e^{s1 t} + B e^{s2 t}, x(0) = x0, x'(0) = 0
    A = (x0 - x_ss) * s2 / (s2 - s1)
    B = (x0 - x_ss) - A
    return np.real(x_ss + A * np.exp(s1 * t) + B * np.exp(s2 * t))


@pytest.mark.parametrize("c", [6.0, 0.5])  # nominal (overdamped) and an underdamped variant
def test_free_motion_matches_linear_second_order_solution(c):
    u, x0 = 1.5, -2e-3
    params = dict(IDEAL, c=c, x0=x0, x_e=0.05)  # membrane far away: no contact
    t, Y = run_fmu("USMPlant", params, 1.0, inputs={"u": lambda t: u})
    x_exact = linear_step_response(P["m"], c, P["k"], P["b"] * u, x0, t)
    assert np.max(np.abs(Y[:, 2] - x_exact)) < 1e-9 * np.max(np.abs(x_exact - x0))
    assert np.all(Y[:, 4] == 0.0)  # no contact, no force


FLAVOURS = ["python", "native"]


def lagged_ramp(m, c, b, u, tau, x0, t):
    """(x, v) of m x'' + c x' = b u_a, u_a' = (u - u_a)/tau, from rest at x0 with u_a(0) = 0, closed form."""
    T = m / c
    v = b * u / c * (1.0 - (T * np.exp(-t / T) - tau * np.exp(-t / tau)) / (T - tau))
    x = x0 + b * u / c * (t - (T * T * (1.0 - np.exp(-t / T)) - tau * tau * (1.0 - np.exp(-t / tau))) / (T - tau))
    return x, v


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_step_through_the_drive_lag_matches_the_closed_form(flavour):
    tau, u, x0 = 3e-3, 2.0, -2e-3
    params = dict(IDEAL, k=0.0, tau_u=tau, x0=x0, x_e=0.05)   # free motion, no spring: third order, closed form
    t, Y = run_fmu("USMPlant", params, 0.1, inputs={"u": lambda t: u}, flavour=flavour)
    x, v = lagged_ramp(P["m"], P["c"], P["b"], u, tau, x0, t)
    # the splitting holds u_a at its midpoint value over each inner step h: the midpoint rule's relative
    # error (h/tau)^2/24 on the thrust, h = h_max = 0.2 ms; 2x for the accumulation over the lag's transient
    bound = 2.0 * (P["h_max"] / tau) ** 2 / 24.0
    assert np.max(np.abs(Y[:, 3] - v)) <= bound * P["b"] * u / P["c"]
    assert np.max(np.abs(Y[:, 2] - x)) <= bound * P["b"] * u / P["c"] * 0.1
    # without the lag the same step is the plain first-order velocity response: the lag is what changes it
    assert np.max(np.abs(Y[:, 3] - lagged_ramp(P["m"], P["c"], P["b"], u, 1e-12, x0, t)[1])) > 10 * bound


def test_drive_lag_error_is_second_order_in_the_inner_step():
    """Halving h_max divides the deviation from the closed form by ~4 (the Strang splitting's order)."""
    tau, u = 2e-3, 1.0
    errs = []
    for h_max in (5e-4, 2.5e-4, 1.25e-4):   # 2, 4, 8 inner steps per 1 ms
        st = stage.USMStage(dict(IDEAL, k=0.0, tau_u=tau, x0=0.0, x_e=0.05, h_max=h_max))
        worst = 0.0
        for k in range(30):
            st.step(k * 1e-3, 1e-3, u)
            worst = max(worst, abs(st.v_true - lagged_ramp(P["m"], P["c"], P["b"], u, tau, 0.0,
                                                          np.array((k + 1) * 1e-3))[1]))
        errs.append(worst)
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5, errs


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_dead_band_gives_no_thrust_inside_and_the_shifted_speed_outside(flavour):
    u_db = 0.8
    params = dict(IDEAL, k=0.0, u_db=u_db, x0=0.0, x_e=0.05)
    _, Y = run_fmu("USMPlant", params, 0.3, inputs={"u": lambda t: 0.79}, flavour=flavour)
    assert np.all(Y[:, 2] == 0.0) and np.all(Y[:, 3] == 0.0)      # inside the band: not a single ulp of motion
    _, Y = run_fmu("USMPlant", params, 0.3, inputs={"u": lambda t: -2.0}, flavour=flavour)
    # outside: thrust b (u + u_db); the first-order velocity response m v' + c v = b (u + u_db) has settled
    # after 0.3 s = 36 time constants m/c
    assert Y[-1, 3] == pytest.approx(P["b"] * (-2.0 + u_db) / P["c"], rel=1e-9)


def butterworth(f, f_c):
    """H(j 2 pi f) of the 2nd-order Butterworth low-pass with cut-off f_c."""
    s = 1j * f / f_c
    return 1.0 / (s * s + 2.0 * stage.BUTTERWORTH_ZETA * s + 1.0)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_sensor_filter_has_the_butterworth_frequency_response(flavour):
    """The measured force is the true contact force through the low-pass: at every frequency the ratio of
    their Fourier components is H(j omega) (the filter is linear, whatever the stage does)."""
    f_c, h = 200.0, 1e-4
    # a linear spring membrane (n = 1) and no friction keep the stage linear and in contact
    params = dict(IDEAL, f_filter=f_c, n=1.0, k_e=500.0, c_e=0.0, x0=3e-4)
    u0 = (P["k"] + 500.0) * 3e-4 / P["b"]
    for f in (50.0, 200.0, 400.0):
        t, Y = run_fmu("USMPlant", params, 0.3, h=h, inputs={"u": lambda t: u0 + 0.3 * math.sin(2 * math.pi * f * t)},
                       flavour=flavour)
        # from 0.2 s (the stage's transient, c/2m = 60 1/s, has decayed by e^-12) over 0.1 s: whole periods,
        # so the constant part of the force (the preload) does not leak into the Fourier component
        keep = (t >= 0.2 - h / 2) & (t < 0.3 - h / 2)
        phasor = np.exp(-2j * math.pi * f * t[keep])
        ratio = np.sum(Y[keep, 1] * phasor) / np.sum(Y[keep, 4] * phasor)
        # RK4 on omega h <= 0.25: the filter's discretisation error is below 1e-5 of H
        assert abs(ratio - butterworth(f, f_c)) < 1e-4 * abs(butterworth(f, f_c)), (f, ratio, butterworth(f, f_c))


@pytest.mark.parametrize("layers", [1, 2, 3])
def test_static_contact_force_and_position_match_hc_and_eq7(layers):
    env = stage.membrane(layers)
    f_target = 0.12
    x_s = stage.static_position(f_target, env["k_e"], env["n"])  # (7)
    u = (P["k"] * x_s + f_target) / P["b"]  # static balance of (1) with f_e = f_target
    params = dict(IDEAL, **env, x0=x_s - 1e-4)
    t, Y = run_fmu("USMPlant", params, 1.5, inputs={"u": lambda t: u})
    x_end, f_end = Y[-1, 2], Y[-1, 4]
    assert x_end == pytest.approx(x_s, rel=1e-9)
    assert f_end == pytest.approx(env["k_e"] * (x_end - 0.0) ** env["n"], rel=1e-9)  # (4) at rest
    assert f_end == pytest.approx(f_target, rel=1e-8)
    assert Y[-1, 1] == f_end  # ideal sensor reads the true force


def test_no_force_out_of_contact_and_never_pulling_while_retracting_fast():
    c_e = 1.5 * 10.0 * stage.K_E_LAYER  # upper alpha = 10 s/m: HC would pull at v < -0.067 m/s
    params = dict(IDEAL, c_e=c_e, x0=stage.static_position(0.3, stage.K_E_LAYER, 1.5))
    t, Y = run_fmu("USMPlant", params, 0.2, inputs={"u": lambda t: -10.0})
    x, v, f = Y[:, 2], Y[:, 3], Y[:, 4]
    d = np.clip(x, 0.0, None)
    unclipped = P["k_e"] * d ** 1.5 + c_e * d ** 1.5 * v
    assert np.any((d > 0) & (unclipped < 0)), "scenario must exercise the clipping"
    assert np.all(f >= 0.0)
    assert np.all(f[x <= 0.0] == 0.0)
    assert x[-1] < -1e-3  # it did retract out of contact


def test_friction_dead_zone_presliding_only_below_breakaway():
    base = dict(IDEAL, F_c=P["F_c"], F_s=P["F_s"], x0=0.0, x_e=0.05)
    u_break = P["F_s"] / P["b"]
    ramp = {"u": lambda t: 0.8 * u_break * min(t / 2.0, 1.0)}  # quasi-static, then held
    t, Y = run_fmu("USMPlant", base, 3.0, inputs=ramp)
    # LuGre pre-sliding at v << v_s: z' = x'(1 - sigma_0 z / F_s), z = F / sigma_0 at rest, so
    # x = -(F_s / sigma_0) ln(1 - F / F_s)   (a few um, an independent closed form)
    k2 = np.searchsorted(t, 2.0)
    F = P["b"] * 0.8 * u_break - P["k"] * Y[k2, 2]
    assert Y[k2, 2] == pytest.approx(-(P["F_s"] / P["sigma_0"]) * math.log(1 - F / P["F_s"]), rel=0.01)
    # held below breakaway it settles (overdamped bristles, ~10 ms) and then sticks: no creep
    k25 = np.searchsorted(t, 2.5)
    assert abs(Y[-1, 2] - Y[k25, 2]) < 1e-12 and abs(Y[-1, 3]) < 1e-12
    _, Y = run_fmu("USMPlant", base, 1.0, inputs={"u": lambda t: 1.2 * u_break})
    assert Y[-1, 2] > 1e-3  # above breakaway it slides (millimetres)


def test_hysteresis_is_bounded_and_disturbance_is_reproducible():
    def run(seed: int, amplitude: float):
        core = stage.USMStage({"f_noise": 0.0, "seed": seed})
        w, d = [], []
        for k in range(3000):
            core.step(k * 1e-3, 1e-3, amplitude * math.sin(2 * math.pi * 2.0 * k * 1e-3))
            w.append(core.w)
            d.append(core.f_dist)
        return np.array(w), np.array(d)

    w, d = run(0, 3.0)
    assert np.all(np.abs(w) <= 1.0 + 1e-12)
    assert np.all(np.abs(d) <= P["f_d_max"]) and np.ptp(d) > 0.1 * P["f_d_max"]   # bounded, and there
    # reproducible: a function of the seed and the time alone, bit for bit: the same run again, and a
    # run with another drive (another trajectory); another seed gives another disturbance
    assert np.array_equal(run(0, 3.0)[1], d)
    assert np.array_equal(run(0, 1.0)[1], d)
    assert not np.allclose(run(1, 3.0)[1], d)


def test_same_seed_same_outputs_different_seed_different_noise():
    drive = {"u": lambda t: 0.6 + 0.3 * math.sin(2 * math.pi * t)}
    _, a = run_fmu("USMPlant", {"seed": 3}, 0.5, inputs=drive)
    _, b = run_fmu("USMPlant", {"seed": 3}, 0.5, inputs=drive)
    _, c = run_fmu("USMPlant", {"seed": 4}, 0.5, inputs=drive)
    assert np.array_equal(a, b)
    noise_a, noise_c = a[:, 1] - a[:, 4], c[:, 1] - c[:, 4]
    assert not np.allclose(noise_a, noise_c)
    # the measured-force error is the noise plus quantisation: std near f_noise
    assert np.std(noise_a) == pytest.approx(P["f_noise"], rel=0.15)


def test_quantised_sensors():
    _, Y = run_fmu("USMPlant", {"f_noise": 0.0, "f_filter": 0.0}, 0.05, inputs={"u": lambda t: 0.9})
    res = P["x_resolution"]
    lsb = 2 * P["f_range"] / 2 ** P["adc_bits"]
    assert np.allclose(Y[:, 0] / res, np.round(Y[:, 0] / res), atol=1e-6)
    assert np.all(np.abs(Y[:, 0] - Y[:, 2]) <= res / 2 + 1e-15)
    assert np.all(np.abs(Y[:, 1] - Y[:, 4]) <= lsb / 2 + 1e-15)


def test_communication_step_does_not_change_the_trajectory_beyond_the_stated_error():
    # u held per millisecond in both runs; true outputs compared on the 1 ms grid
    drive = {"u": lambda t: 0.7 + 0.8 * math.sin(2 * math.pi * 0.5 * math.floor(t * 1000 + 1e-9) / 1000)}
    _, a = run_fmu("USMPlant", {}, 2.0, h=1e-3, inputs=drive)
    _, b = run_fmu("USMPlant", {}, 2.0, h=5e-4, inputs=drive)
    b = b[::2]
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 9e-8   # stated x error (docs/plant.md)
    assert np.max(np.abs(a[:, 4] - b[:, 4])) < 2e-5   # stated f_e error


@pytest.mark.parametrize("h", [2e-3, 1e-2])
def test_long_communication_steps_stay_stable(h):
    _, Y = run_fmu("USMPlant", {}, 1.0, h=h, inputs={"u": lambda t: 0.5})
    assert np.all(np.isfinite(Y))
    # static balance reached: k x + f_e = b u - friction, friction within [-F_s, F_s]
    resid = P["b"] * 0.5 - P["k"] * Y[-1, 2] - Y[-1, 4]
    assert abs(resid) <= P["F_s"] + P["f_h_max"] + P["f_d_max"]


@pytest.mark.parametrize("name,value,needle", [
    ("m", -0.05, "m = -0.05 kg is outside"),
    ("n", 0.5, "n = 0.5 is outside"),
    ("c", float("nan"), "c = nan is not finite"),
    ("k_e", float("inf"), "k_e = inf is not finite"),
    ("h_max", 0.0, "h_max = 0.0 s is outside"),
])
def test_bad_parameter_gives_clear_error(name, value, needle):
    with FmuInstance(fmu_path("USMPlant"), "bad") as fmu:
        with pytest.raises(FmuError) as err:
            fmu.set({name: value})
    assert needle in str(err.value)
    assert "'bad'" in str(err.value)


def test_inconsistent_friction_levels_rejected_at_initialisation():
    with FmuInstance(fmu_path("USMPlant"), "bad") as fmu:
        fmu.set({"F_s": 0.05})
        with pytest.raises(FmuError) as err:
            fmu.initialize()
    assert "F_s = 0.05 N must be >= F_c = 0.15 N" in str(err.value)


def test_rest_at_preload_by_default():
    t, Y = run_fmu("USMPlant", {}, 0.0)
    assert Y[0, 4] == pytest.approx(stage.PRELOAD, rel=1e-12)
    assert Y[0, 2] == pytest.approx(brentq(lambda x: P["k_e"] * x ** 1.5 - stage.PRELOAD, 0, 1e-2), rel=1e-10)


def test_force_reference_shapes():
    T = 2.0
    t, Y = run_fmu("ForceReference", {"frequency": 1 / T}, 4.0, outputs=("f_ref",))
    f = Y[:, 0]
    pre, amp = stage.PRELOAD, 0.1
    # rise over T/4 is the quintic smoothstep (independent formula), hold, fall, hold
    k = np.searchsorted(t, 0.2)
    assert f[k] == pytest.approx(pre + amp * (10 * 0.4 ** 3 - 15 * 0.4 ** 4 + 6 * 0.4 ** 5), rel=1e-12)
    assert f[np.searchsorted(t, 0.75)] == pytest.approx(pre + amp)
    assert f[np.searchsorted(t, 1.75)] == pytest.approx(pre)
    assert np.allclose(f[: len(t) // 2], f[len(t) // 2: -1])  # periodic
    assert f.min() >= pre - 1e-15 and f.max() <= pre + amp + 1e-15
    assert smoothstep(0.5) == pytest.approx(0.5)
    _, S = run_fmu("ForceReference", {"shape": 1, "t_start": 0.5}, 1.0, outputs=("f_ref",))
    assert S[499, 0] == pre and S[501, 0] == pre + amp
    _, R = run_fmu("ForceReference", {"shape": 2, "frequency": 2.0}, 1.0, outputs=("f_ref",))
    assert R[250, 0] == pytest.approx(pre + amp * 0.5) and R[-1, 0] == pytest.approx(pre + amp)
    _, C = run_fmu("ForceReference", {"shape": 0, "preload": 0.08}, 0.1, outputs=("f_ref",))
    assert np.all(C[:, 0] == 0.08)
