"""Ultrasonic-motor stage touching a Hunt-Crossley soft membrane, with its sensors (pure core).

Stage dynamics, paper eq. (1), x positive towards the membrane:

    m x'' + c x' + k x + f_c + f_h + f_d = b u - f_e                                     # (1)

| symbol | code        | unit        | meaning                                             |
|--------|-------------|-------------|-----------------------------------------------------|
| m      | m           | kg          | effective moving mass                               |
| c      | c           | N s/m       | effective damping                                   |
| k      | k           | N/m         | effective stiffness                                 |
| b      | b           | N/V         | electromechanical ratio                             |
| u      | u           | V           | drive command (zero-order hold over a step)         |
| f_c    | f_fric      | N           | LuGre friction (Canudas de Wit 1995)                 |
| f_h    | f_hyst      | N           | bounded Bouc-Wen hysteresis (n = 1, gamma = 0)      |
| f_d    | f_dist      | N           | bounded, slowly varying disturbance                 |
| f_e    | f_true      | N           | Hunt-Crossley contact force, eq. (4)                |

Friction, LuGre, with bristle deflection z [m]:
    g(v)  = F_c + (F_s - F_c) exp(-(v/v_s)^2)
    z'    = v - sigma_0 |v| z / g(v)
    f_c   = sigma_0 z + sigma_1 z' + sigma_2 v
Off when F_c = F_s = 0.

Hysteresis, Bouc-Wen with n = 1, gamma = 0 (the Dahl form), w dimensionless, |w| <= 1:
    w'  = (|v| / x_h) (sign(v) - w),    f_h = f_h_max w
Off when f_h_max = 0.

Disturbance: f_d(t) = f_d_max sum_i a_i sin(2 pi nu_i t + phi_i), sum a_i = 1, so |f_d| <= f_d_max
and |f_d'| <= 2 pi f_d_fmax f_d_max (Assumption 1). Frequencies, phases and weights come from `seed`.
Off when f_d_max = 0.

Drive (the PILine driver and the friction drive between the command u and the thrust b u_d):
    tau_u u_a' = u - u_a                                                              # (d1)
    u_d = u_a - u_db sign(u_a) for |u_a| > u_db, else 0                               # (d2)
The thrust b u_d replaces b u in (1). Lag off when tau_u = 0 (u_a = u), dead band off when u_db = 0.

Environment, Hunt-Crossley, d = x - x_e:
    f_e = k_e d^n + c_e d^n x'   for d > 0, clipped at 0 (never pulling); 0 out of contact    # (4)

Sensors (sampled at each communication point): position quantised to `x_resolution`
(round to nearest). The force-sensor chain: f_e through the amplifier's 2nd-order Butterworth
low-pass, w = 2 pi f_filter,
    y'' + 2 zeta w y' + w^2 y = w^2 f_e,   zeta = 1/sqrt(2)                           # (s1)
(off when f_filter = 0: y = f_e), then the converter: y + N(0, f_noise^2) quantised by a `adc_bits`
converter spanning +/- `f_range` and clipped to that span. Noise-free `x_true`, `v_true`, `f_true` are outputs too.

Numerics: each communication step H is split into n = ceil(H / h_max) equal inner steps
h = H / n. Per inner step, Strang splitting:
 1. half a step of the exact flow of the stiff first-order states z (bristles) and w
    (hysteresis) with v frozen (exponential update: unconditionally stable however fast the
    stage slides), and of the drive u_a with u held (d1);
 2. a classical RK4 step of (x, v) with z, w, u_a held, friction f_c = sigma_0 z + sigma_1 z'(v)
    and the contact force (4) evaluated at every stage, and of the filter (y, y') (s1) driven by
    those contact forces;
 3. the second half step of 1.
With friction and hysteresis off this is plain RK4. Measured against h_max = 1 us
(`python -m plant_fmu.accuracy`, all effects on, stick-slip, contact and free motion at up to
0.3 m/s): the default h_max = 0.2 ms keeps |x error| <= 9e-8 m (below the 0.3 um encoder step)
and |f_e error| <= 2e-5 N (below the 0.45 mN force-converter step); see docs/plant.md.

Bounded work: a communication step takes at most MAX_SUBSTEPS inner steps; a step that needs more
(h_max tiny, or H huge) raises ValueError naming H and h_max before anything changes, instead of
running for minutes (issue 22).

Divergence: after every communication step the true position must lie within the stage travel
[x_min, x_max] and the true contact force within the sensor range f_range; otherwise `step`
raises `DivergenceError` ("diverged: ..."): the run has left the modelled, physical regime.
"""
from __future__ import annotations

import math
import random

from ..runtime.interface import INPUT, INTEGER, OUTPUT, PARAMETER, ParameterError, Var, check_values

# ---- nominal values, each with its provenance ----------------------------------------------------
PRELOAD = 0.05          # N, estimate (docs/parameter-sources.md): keeps the tool in contact under a 0.1 N S-curve
N_HC = 1.5              # 1, estimate (docs/parameter-sources.md): plausible 1.2-2.5 for thin polymer films
K_E_LAYER = 7.0e3       # N/m^1.5 per layer, estimate (docs/parameter-sources.md): 0.1 N at ~0.6 mm for one layer
ALPHA_HC = 0.5          # s/m, estimate: c_e = 1.5 alpha k_e with alpha in 0.2-10 s/m (docs/parameter-sources.md)
M_STAGE = 0.05          # kg, estimate (docs/parameter-sources.md): moving mass of the M-663 carriage + tool
SIGMA_0 = 1.0e5         # N/m, estimate (docs/parameter-sources.md): pre-sliding of F_c/sigma_0 = 1.5 um
BUTTERWORTH_ZETA = 0.7071067811865476   # 1/sqrt(2): the damping ratio of a 2nd-order Butterworth low-pass
FILTER_OMEGA_H_MAX = 0.5                # largest 2 pi f_filter h_max: RK4 resolves the filter to ~1e-4 relative
# the force-sensor chain (docs/parameter-sources.md): FS1500NS 0.12 mV/g at 5 V = 12.2 mV/N; an amplifier maps
# the sensor's 0-1500 g (14.7 N) onto the converter's 10 V; the DS1104's 16-bit ADC has SNR > 80 dB
ADC_FULL_SCALE = 10.0                   # V, DS1104 ADC input range +/-10 V
ADC_SNR_DB = 80.0                       # dB, DS1104 16-bit ADC: SNR > 80 dB (a bound: the noise is at most this)
F_FULL_SCALE = 14.7                     # N, FS1500NS range 0-1500 g
F_NOISE_ADC = ADC_FULL_SCALE / math.sqrt(2.0) * 10.0 ** (-ADC_SNR_DB / 20.0) * F_FULL_SCALE / ADC_FULL_SCALE

# the plant of the project's earlier rounds (parameter set plant_ideal_chain.ssv): a drive that follows the
# command at once, the force sampled without the sensor chain's filter, 1 mN of noise
IDEAL_CHAIN = {"tau_u": 0.0, "f_filter": 0.0, "f_noise": 1.0e-3}

# the calibrated plant (parameter set plant_calibrated.ssv; docs/calibration.md): the sourced plant with the one
# parameter the paper's numbers identify, the measured force noise, calibrated on one cell (BCITSMC's Table II
# e_rms at 0.5 Hz, Gauss-Seidel: 1.6 mN) within its sourced range (the DS1104's converters: <= 1.04 mN for the
# 16-bit, <= 5.8 mN for the 12-bit ones), interpolated in scenarios/sweeps/calibration_noise.toml
CALIBRATED = {"f_noise": 1.34e-3}


def static_position(force: float, k_e: float, n: float, x_e: float = 0.0) -> float:
    """Static contact position for a contact force, eq. (7): x_s = x_e + (f / k_e)^(1/n)."""
    return x_e + (force / k_e) ** (1.0 / n)  # (7)


def membrane(layers: int) -> dict:
    """Hunt-Crossley parameters of 1, 2 or 3 stacked membrane layers.

    Estimate (docs/parameter-sources.md): stiffness scales with the number of layers (k_e = 7e3, 1.4e4,
    2.1e4 N/m^1.5); the same damping ratio alpha, so c_e = 1.5 alpha k_e; the same n.
    """
    if layers not in (1, 2, 3):
        raise ParameterError(f"layers = {layers!r}: the membrane parameter sets are for 1, 2 or 3 layers")
    k_e = K_E_LAYER * layers
    return {"k_e": k_e, "c_e": 1.5 * ALPHA_HC * k_e, "n": N_HC}


_ONE = membrane(1)
X0_PRELOAD = static_position(PRELOAD, _ONE["k_e"], N_HC)

PARAMETERS = (
    # stage, eq. (1)
    Var("m", PARAMETER, "kg", M_STAGE, "effective moving mass",
        "estimate (docs/parameter-sources.md): M-663 carriage plus tool, range 0.03-0.1 kg", lo=0.0, lo_open=True),
    Var("c", PARAMETER, "N.s/m", 6.0, "effective viscous damping",
        "estimate (docs/parameter-sources.md): linear force-velocity curve, ~2 N stall / ~0.25 m/s at 10 V gives 5-8 N s/m",
        lo=0.0),
    Var("k", PARAMETER, "N/m", 10.0, "effective stiffness",
        "estimate (docs/parameter-sources.md): 0-50 N/m, no real spring in the stage", lo=0.0),
    Var("b", PARAMETER, "N/V", 0.2, "electromechanical ratio",
        "estimate (docs/parameter-sources.md): ~2 N stall force at 10 V", lo=0.0, lo_open=True),
    # the drive: the PILine driver and the piezo friction drive between the command u and the thrust b u_d
    Var("tau_u", PARAMETER, "s", 6.0e-4, "drive lag: time constant of the thrust's response to the command (0: off)",
        "estimate (docs/parameter-sources.md): the thrust follows the vibration amplitude of the ~155 kHz "
        "resonator, whose envelope builds up with Q/(pi f0) = 0.2-2 ms for Q 100-1000; 0.6 ms, the geometric mean",
        lo=0.0),
    Var("u_db", PARAMETER, "V", 0.0, "dead band of the drive: no thrust for |u_a| <= u_db (0: off)",
        "estimate (docs/parameter-sources.md): a USM moves only once the vibration force beats static friction "
        "(dead zone 0.5-1.5 V); the LuGre breakaway F_s/b = 1 V already models it, so off by default "
        "(a separate band would count it twice); for studies", lo=0.0),
    # friction (LuGre)
    Var("F_c", PARAMETER, "N", 0.15, "Coulomb friction level (0 with F_s = 0: friction off)",
        "estimate (docs/parameter-sources.md): 0.1-0.2 N", lo=0.0),
    Var("F_s", PARAMETER, "N", 0.2, "static (breakaway) friction level",
        "estimate (docs/parameter-sources.md): about 1.3 F_c", lo=0.0),
    Var("v_s", PARAMETER, "m/s", 1.0e-3, "Stribeck velocity",
        "estimate (docs/parameter-sources.md): about 1 mm/s", lo=0.0, lo_open=True),
    Var("sigma_0", PARAMETER, "N/m", SIGMA_0, "LuGre bristle stiffness",
        "estimate (docs/parameter-sources.md): pre-sliding of a few um", lo=0.0, lo_open=True),
    Var("sigma_1", PARAMETER, "N.s/m", 2.0 * math.sqrt(SIGMA_0 * M_STAGE), "LuGre bristle damping",
        "estimate (docs/parameter-sources.md): 2 sqrt(sigma_0 m), critically damped bristles", lo=0.0),
    Var("sigma_2", PARAMETER, "N.s/m", 0.0, "LuGre viscous friction",
        "estimate: 0, the viscous part is already in c", lo=0.0),
    # hysteresis (Bouc-Wen, n = 1, gamma = 0)
    Var("f_h_max", PARAMETER, "N", 0.02, "hysteresis force bound (0: hysteresis off)",
        "estimate (docs/parameter-sources.md): at most about 0.02 N for a friction-driven USM", lo=0.0),
    Var("x_h", PARAMETER, "m", 1.0e-5, "hysteresis characteristic displacement",
        "estimate: of the order of the pre-sliding range, 10 um", lo=0.0, lo_open=True),
    # disturbance
    Var("f_d_max", PARAMETER, "N", 0.01, "disturbance bound (0: disturbance off)",
        "estimate (docs/parameter-sources.md): bounded, about 0.01-0.02 N", lo=0.0),
    Var("f_d_fmax", PARAMETER, "Hz", 1.0, "highest frequency in the disturbance",
        "estimate: 'slowly varying' (heat, cable drag), below the 0.25-1 Hz references' harmonics",
        lo=0.0, lo_open=True),
    # environment, eq. (4)
    Var("k_e", PARAMETER, "N/m^n", _ONE["k_e"], "Hunt-Crossley stiffness (one membrane layer)",
        "estimate (docs/parameter-sources.md): 0.1 N at about 0.6 mm for one layer", lo=0.0, lo_open=True),
    Var("c_e", PARAMETER, "N.s/m^(n+1)", _ONE["c_e"], "Hunt-Crossley damping",
        "estimate (docs/parameter-sources.md): 1.5 alpha k_e with alpha = 0.5 s/m", lo=0.0),
    Var("n", PARAMETER, "1", N_HC, "Hunt-Crossley exponent",
        "estimate (docs/parameter-sources.md): about 1.5", lo=1.0),
    Var("x_e", PARAMETER, "m", 0.0, "membrane rest position (contact when x > x_e)",
        "choice: stage coordinate origin at the membrane surface"),
    # sensors
    Var("x_resolution", PARAMETER, "m", 3.0e-7, "encoder resolution (0: ideal)",
        "datasheet: PI M-663 minimum incremental motion 0.3 um (paper section II)", lo=0.0),
    Var("f_noise", PARAMETER, "N", F_NOISE_ADC, "force-sensor noise standard deviation at the converter (0: ideal)",
        "estimate (docs/parameter-sources.md): the DS1104 16-bit ADC's SNR > 80 dB is 0.71 mV rms at most on its "
        "+/-10 V, i.e. 1.04 mN through an amplifier that maps the FS1500NS's 14.7 N onto 10 V; the bridge's "
        "Johnson noise and the amplifier's (~12 nV/sqrt(Hz), AD620/INA128 datasheets) give ~0.02 mN: negligible",
        lo=0.0),
    Var("f_filter", PARAMETER, "Hz", 200.0, "cut-off of the sensor chain's 2nd-order Butterworth low-pass (0: off)",
        "estimate (docs/parameter-sources.md): the DS1104 has no anti-alias filter, so the amplifier carries one; "
        "a fifth of the 1 kHz sampling rate (-16 dB at the 500 Hz Nyquist frequency); low-frequency group delay "
        "sqrt(2)/(2 pi f_filter) = 1.1 ms", lo=0.0),
    Var("f_range", PARAMETER, "N", 14.7, "force converter span +/- f_range",
        "datasheet: FS1500NS 0-1500 g = 14.7 N", lo=0.0, lo_open=True),
    Var("adc_bits", PARAMETER, "1", 16, "force converter resolution in bits (0: not quantised)",
        "datasheet: dSPACE DS1104 16-bit ADC (assumed, docs/parameter-sources.md)", lo=0, hi=32, type=INTEGER),
    Var("seed", PARAMETER, "1", 0, "seed of the noise and disturbance generators",
        "choice", lo=0, hi=2**31 - 1, type=INTEGER),
    # initial state
    Var("x0", PARAMETER, "m", X0_PRELOAD, "initial position",
        "eq. (7): resting in contact at the preload 0.05 N on one layer"),
    Var("v0", PARAMETER, "m/s", 0.0, "initial velocity", "choice: at rest"),
    # numerics
    Var("h_max", PARAMETER, "s", 2.0e-4, "largest inner integration step",
        "measured: python -m plant_fmu.accuracy (docs/plant.md)", lo=0.0, lo_open=True, hi=1e-3),
    # stage travel: a position outside it means the simulation diverged
    Var("x_min", PARAMETER, "m", -9.5e-3, "lower end of the stage travel",
        "datasheet: PI M-663 travel range 19 mm; choice: centred on the membrane surface x_e = 0"),
    Var("x_max", PARAMETER, "m", 9.5e-3, "upper end of the stage travel",
        "datasheet: PI M-663 travel range 19 mm; choice: centred on the membrane surface x_e = 0"),
)

INPUTS = (
    Var("u", INPUT, "V", 0.0, "drive command"),
)

OUTPUTS = (
    Var("x", OUTPUT, "m", X0_PRELOAD, "measured position (encoder model)"),
    Var("f", OUTPUT, "N", PRELOAD, "measured contact force (sensor model)"),
    Var("x_true", OUTPUT, "m", X0_PRELOAD, "true position"),
    Var("v_true", OUTPUT, "m/s", 0.0, "true velocity"),
    Var("f_true", OUTPUT, "N", PRELOAD, "true contact force, eq. (4)"),
)

VARIABLES = PARAMETERS + INPUTS + OUTPUTS


def validate(values: dict) -> dict:
    """Full parameter dict from defaults + `values`, range-checked and cross-checked."""
    p = check_values(PARAMETERS, values)
    friction = p["F_c"] > 0.0 or p["F_s"] > 0.0
    if friction and p["F_c"] <= 0.0:
        raise ParameterError(f"F_c = {p['F_c']!r} N: with static friction F_s > 0 the Coulomb level F_c must be > 0")
    if friction and p["F_s"] < p["F_c"]:
        raise ParameterError(f"F_s = {p['F_s']!r} N must be >= F_c = {p['F_c']!r} N (static friction at least Coulomb)")
    if not p["x_min"] < p["x_max"]:
        raise ParameterError(f"stage travel: x_min = {p['x_min']!r} m must be < x_max = {p['x_max']!r} m")
    if 2.0 * math.pi * p["f_filter"] * p["h_max"] > FILTER_OMEGA_H_MAX:
        raise ParameterError(f"f_filter = {p['f_filter']!r} Hz needs h_max <= {FILTER_OMEGA_H_MAX!r} / (2 pi f_filter) = "
                             f"{FILTER_OMEGA_H_MAX / (2.0 * math.pi * p['f_filter'])!r} s (h_max = {p['h_max']!r} s)")
    if not p["x_min"] <= p["x0"] <= p["x_max"]:
        raise ParameterError(f"x0 = {p['x0']!r} m is outside the stage travel [{p['x_min']!r}, {p['x_max']!r}] m")
    return p


#: the most inner steps one communication step may take (a step that needs more is refused): 10^5,
#: ~0.1 s of the C core and ~1 s of this one; the default h_max takes 5 per 1 ms step
MAX_SUBSTEPS = 100_000


class DivergenceError(ArithmeticError):
    """The simulated stage left its travel or the contact force left the sensor range."""


class USMStage:
    """The plant core. `step(t, H, u)` advances [t, t+H) with u held; outputs are attributes."""

    def __init__(self, params: dict):
        p = validate(params)
        self.p = p
        self.m, self.c, self.k, self.b = p["m"], p["c"] + p["sigma_2"], p["k"], p["b"]
        self.friction = p["F_c"] > 0.0 or p["F_s"] > 0.0
        self.hysteresis = p["f_h_max"] > 0.0
        self.k_e, self.c_e, self.n, self.x_e = p["k_e"], p["c_e"], p["n"], p["x_e"]
        self.h_max = p["h_max"]
        self.x = p["x0"]
        self.v = p["v0"]
        self.z = 0.0      # bristle deflection [m]
        self.w = 0.0      # hysteresis state [1]
        self.u_a = 0.0    # lagged drive command [V] (d1): the drive is idle before the first command
        self.f_dist = 0.0
        self.tau_u = p["tau_u"]
        self.filter = p["f_filter"] > 0.0
        om = 2.0 * math.pi * p["f_filter"]
        self.w2_f, self.bw_f = om * om, 2.0 * BUTTERWORTH_ZETA * om   # (s1)
        # the sensor chain has settled on the initial contact force before the run starts
        self.y = self.contact_force(self.x, self.v)   # filtered force [N]
        self.yd = 0.0                                  # its rate [N/s]
        self._noise = random.Random(f"usmforce-noise-{p['seed']}")
        self._dist = self._disturbance_terms(p)
        bits = p["adc_bits"]
        self._lsb = 2.0 * p["f_range"] / 2 ** bits if bits > 0 else 0.0
        self._stage, self._half_flow = self._stage_function(), self._half_flow_function()
        self.sample(0.0)

    @staticmethod
    def _disturbance_terms(p):
        if p["f_d_max"] <= 0.0:
            return ()
        rng = random.Random(f"usmforce-disturbance-{p['seed']}")
        raw = [(rng.uniform(0.2, 1.0), rng.uniform(0.05, 1.0) * p["f_d_fmax"], rng.uniform(0.0, 2.0 * math.pi))
               for _ in range(4)]
        total = 0.0  # left to right, as sum() did up to Python 3.11 (3.12 compensates) and as the C twin does
        for a, _, _ in raw:
            total += a
        return tuple((p["f_d_max"] * a / total, 2.0 * math.pi * nu, phi) for a, nu, phi in raw)

    def contact_force(self, x: float, v: float) -> float:
        """Hunt-Crossley force (4), zero out of contact and never pulling."""
        d = x - self.x_e
        if d <= 0.0:
            return 0.0
        dn = d ** self.n
        f = self.k_e * dn + self.c_e * dn * v  # (4)
        return f if f > 0.0 else 0.0

    def _stage_function(self):
        """One RK4 stage, stage(bu, xs, vs, z, f_dist, fhw, sz) -> (acceleration (1), contact force (4)) at the
        stage's (xs, vs), with the LuGre force at (xs, vs) and the bristle and hysteresis states z, w held
        (fhw = f_h_max w, sz = sigma_0 z). The parameters are bound here, once per core: a stage looks
        nothing up."""
        m, c, k = self.m, self.c, self.k
        k_e, c_e, n, x_e = self.k_e, self.c_e, self.n, self.x_e
        p = self.p
        friction, sigma_0, sigma_1, v_s = self.friction, p["sigma_0"], p["sigma_1"], p["v_s"]
        F_c, dF = p["F_c"], p["F_s"] - p["F_c"]
        exp = math.exp

        def stage(bu, xs, vs, z, f_dist, fhw, sz):
            d = xs - x_e
            fe = 0.0
            if d > 0.0:
                dn = d ** n
                fe = k_e * dn + c_e * dn * vs  # (4)
                if fe < 0.0:
                    fe = 0.0
            f = bu - c * vs - k * xs - fe - f_dist - fhw
            if friction:
                q = (vs / v_s) ** 2
                g = F_c + dF * exp(-q) if q < 40.0 else F_c
                f -= sz + sigma_1 * (vs - sigma_0 * (vs if vs >= 0.0 else -vs) * z / g)
            return f / m, fe  # (1)
        return stage

    def _half_flow_function(self):
        """Half a step of the exact flow of the bristles z and the hysteresis w with v frozen,
        half_flow(v, z, w, half) -> (z, w); the parameters bound here, once per core."""
        p = self.p
        friction, hysteresis = self.friction, self.hysteresis
        sigma_0, v_s, x_h = p["sigma_0"], p["v_s"], p["x_h"]
        F_c, dF = p["F_c"], p["F_s"] - p["F_c"]
        exp = math.exp

        def half_flow(v, z, w, half):
            if friction:
                q = (v / v_s) ** 2
                a = sigma_0 * (v if v >= 0.0 else -v) / (F_c + dF * exp(-q) if q < 40.0 else F_c)
                if a * half > 1e-12:
                    zss = v / a
                    z = zss + (z - zss) * exp(-a * half)
                else:
                    z = z + v * half
            if hysteresis and v != 0.0:
                sv = 1.0 if v > 0.0 else -1.0
                w = sv + (w - sv) * exp(-(v if v >= 0.0 else -v) * half / x_h)
            return z, w
        return half_flow

    def step(self, t: float, H: float, u: float) -> None:
        """Advance [t, t+H) with u held: n equal inner steps, each a Strang splitting of the first-order
        states (bristles z, hysteresis w, drive u_a: exact flows over half a step) around an RK4 step of
        the stage (x, v) and the sensor filter (y, y'). Where (v/v_s)^2 >= 40 the Stribeck term
        dF exp(-(v/v_s)^2) is below half an ulp of F_c and is skipped: the same double either way."""
        n_sub = self._substeps(H)
        h = H / n_sub
        half = 0.5 * h
        p = self.p
        x, v, z, w, ua, y, yd = self.x, self.v, self.z, self.w, self.u_a, self.y, self.yd
        dist, f_h_max, sigma_0, u_db = self._dist, p["f_h_max"], p["sigma_0"], p["u_db"]
        lag = self.tau_u > 0.0
        e_u = math.exp(-half / self.tau_u) if lag else 0.0   # drive lag (d1): exact flow over half a step
        if not lag:
            ua = u
        filt, w2, bw = self.filter, self.w2_f, self.bw_f
        stage, half_flow, b, sin = self._stage, self._half_flow, self.b, math.sin
        f_dist = 0.0
        for i in range(n_sub):
            z, w = half_flow(v, z, w, half)
            if lag:
                ua = u + (ua - u) * e_u                                       # (d1)
            if dist:
                f_dist = 0.0
                tm = t + (i + 0.5) * h
                for a_i, om, phi in dist:
                    f_dist += a_i * sin(om * tm + phi)
            # drive force b u_d, u_d = the lagged command through the dead band (d2)
            ud = ua - u_db if ua > u_db else (ua + u_db if ua < -u_db else 0.0)
            bu = b * ud
            fhw = f_h_max * w
            sz = sigma_0 * z
            a1, fe1 = stage(bu, x, v, z, f_dist, fhw, sz)
            v2 = v + half * a1
            a2, fe2 = stage(bu, x + half * v, v2, z, f_dist, fhw, sz)
            v3 = v + half * a2
            a3, fe3 = stage(bu, x + half * v2, v3, z, f_dist, fhw, sz)
            v4 = v + h * a3
            a4, fe4 = stage(bu, x + h * v3, v4, z, f_dist, fhw, sz)
            x += h * (v + 2.0 * v2 + 2.0 * v3 + v4) / 6.0
            v += h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
            if filt:
                # the sensor chain's 2nd-order Butterworth low-pass (s1) driven by the stage's contact forces
                g1 = w2 * (fe1 - y) - bw * yd                                 # (s1)
                yb, ydb = y + half * yd, yd + half * g1
                g2 = w2 * (fe2 - yb) - bw * ydb                               # (s1)
                yc, ydc = y + half * ydb, yd + half * g2
                g3 = w2 * (fe3 - yc) - bw * ydc                               # (s1)
                ye, yde = y + h * ydc, yd + h * g3
                g4 = w2 * (fe4 - ye) - bw * yde                               # (s1)
                y += h * (yd + 2.0 * ydb + 2.0 * ydc + yde) / 6.0
                yd += h * (g1 + 2.0 * g2 + 2.0 * g3 + g4) / 6.0
            z, w = half_flow(v, z, w, half)
            if lag:
                ua = u + (ua - u) * e_u                                       # (d1)
        self.x, self.v, self.z, self.w, self.u_a, self.y, self.yd = x, v, z, w, ua, y, yd
        self.f_dist = f_dist
        self.sample(t + H)
        self._check_range(t + H)

    def _substeps(self, H: float) -> int:
        """The number of equal inner steps of at most h_max in a communication step H (at most MAX_SUBSTEPS)."""
        n_sub = max(1, math.ceil(H / self.h_max - 1e-9))
        if n_sub > MAX_SUBSTEPS:
            raise ValueError(f"communication step H = {H!r} s needs {n_sub} inner steps of h_max = {self.h_max!r} s, "
                             f"more than the {MAX_SUBSTEPS} one step may take (raise h_max or shorten the step)")
        return n_sub

    def _check_range(self, t: float) -> None:
        """DivergenceError if the stage left its travel or the true force the sensor range at t."""
        p = self.p
        if not p["x_min"] <= self.x <= p["x_max"]:
            raise DivergenceError(f"diverged: position x = {self.x!r} m at t = {t:.6g} s beyond the stage travel "
                                  f"[{p['x_min']!r}, {p['x_max']!r}] m")
        if not self.f_true <= p["f_range"]:
            raise DivergenceError(f"diverged: contact force f = {self.f_true!r} N at t = {t:.6g} s beyond the "
                                  f"sensor range +/- {p['f_range']!r} N")

    def sample(self, t: float) -> None:
        """Sensor models at a communication point."""
        p = self.p
        x = self.x
        self.x_true = x
        self.v_true = self.v
        self.f_true = self.contact_force(x, self.v)
        res = p["x_resolution"]
        self.x_meas = round(x / res) * res if res > 0.0 else x
        f = self.y if self.filter else self.f_true
        if p["f_noise"] > 0.0:
            f += self._noise.gauss(0.0, p["f_noise"])
        lsb = self._lsb
        if lsb > 0.0:
            f = round(f / lsb) * lsb
        rng = p["f_range"]
        self.f_meas = rng if f > rng else (-rng if f < -rng else f)
