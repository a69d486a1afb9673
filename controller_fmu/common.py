"""Shared parts of the four force-tracking impedance controllers (pure Python, shipped in every
controller FMU).

Contents
- `sig(x, p)` = |x|^p sign(x) and `sign(x)`, as in (19).
- `saturate(u, u_max)`.
- `Differentiator`: a third-order linear observer that estimates position, velocity and
  acceleration from the sampled, quantised encoder position, with bandwidth `omega_d`.
- `first_order_step`: the exact zero-order-hold update of y' = -a y + w, used for the filtered
  force error (42) and the SMCC filter (45).
- `ImpedanceError`: the impedance error pieces (3), (16)-(18), (42) for a constant desired
  position `x_d`.
- `project(K, lo, hi)`: the discrete projection operator (41).
- `LawBase`: the set-up and the step template of every impedance law (a law writes its own
  equations in `control()`), with `may_integrate`, the one conditional-integration test.
- `SlidingLaw`: LawBase with the integral terminal sliding function (19) and the adaptive gain
  K_s^ (33)/(41) of BCITSMC and ITSMC; `sliding_parameters` and `adaptive_gain_parameters` their
  parameter rows.
- `common_parameters(...)`: the COMMON parameter table (nominal model, impedance, actuator
  limit, differentiator bandwidth); every law's table starts with it. `law_tables` (design,
  tuned and full tables) and `validator` (validate() from the list of a law's cross checks).
- `check_common(p)`: cross-parameter checks shared by all laws; `check_adaptive_bounds(p)` those of
  the adaptive gain. Each names its C twin (`c_twin`): the C <L>_check is generated from the list.

Conventions of every law (see docs/controllers.md)
- e_p = x - x_d (position error, x_d constant, so de_p = v, dde_p = a), e_f = f - f_ref (force
  error, measured force f), as in (3).
- Impedance normalised by m_i: C_i = c_i/m_i [1/s], K_i = k_i/m_i [1/s^2], K_f = k_f/m_i
  [m/(N s^2)] (17). With m_i in kg, c_i in N s/m, k_i in N/m, k_f is dimensionless (N/N).
- Sampling: `step(h, x, f, f_ref)` is called at t_k with the samples at t_k and returns u_k,
  held by the plant over [t_k, t_k + h). Internal integrators are advanced over that interval
  with their integrands at t_k (forward Euler; a pure integral is stable for every h), linear
  filters by their exact update; the differentiator incorporates the new sample at t_k with the
  interval h of the previous call.
- Anti-windup (conditional integration, per integrator): when the unsaturated output exceeds
  u_max, the update of an integrator state over the step is discarded if its own effect on u
  (partial derivative of u times the increment) points further into saturation; adaptive gains
  are frozen. Testing each state separately (not the whole vector at once) avoids a deadlock in
  which one state's push holds all the others frozen. Filters and the differentiator always run.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..runtime.interface import INPUT, OUTPUT, PARAMETER, ParameterError, Var, check_values


# ---- elementary functions -----------------------------------------------------------------------
def sign(x: float) -> float:
    """sign(x) with sign(0) = 0."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def sig(x: float, p: float) -> float:
    """sig(x)^p = |x|^p sign(x), as defined below (19)."""
    if x > 0.0:
        return x ** p
    if x < 0.0:
        return -((-x) ** p)
    return 0.0


def saturate(u: float, u_max: float) -> float:
    """Clip u to [-u_max, u_max]."""
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u


def project(k_hat: float, lo: float, hi: float) -> float:
    """Discrete form of the projection operator (41): keep the estimate inside [lo, hi].

    (41) sets the update to zero when the estimate is at a bound and the update points outwards;
    for a forward-Euler step this is the same as clipping the updated estimate to the bounds
    (an estimate starting inside stays inside, and one at a bound can leave it only inwards).
    """
    if k_hat > hi:
        return hi
    if k_hat < lo:
        return lo
    return k_hat


def first_order_step(y: float, a: float, w: float, h: float) -> float:
    """Exact update over h of y' = -a y + w with w held (zero-order hold), for a >= 0."""
    if a <= 0.0:
        return y + h * w
    e = math.exp(-a * h)
    return e * y + (1.0 - e) / a * w


# ---- differentiator ----------------------------------------------------------------------------
class Differentiator:
    """Velocity and acceleration estimates from the sampled, quantised position.

    A linear observer for a triple integrator (x''' = 0), with all three error poles at
    -omega_d:

        xh' = vh + 3 w   (x - xh)
        vh' = ah + 3 w^2 (x - xh)
        ah' =      w^3   (x - xh)                w = omega_d [rad/s]

    Transfer functions from the position x:
        xh/x = (3 w s^2 + 3 w^2 s + w^3) / (s + w)^3
        vh/x = s (3 w^2 s + w^3) / (s + w)^3         -> s      for |s| << w
        ah/x = s^2 w^3 / (s + w)^3                   -> s^2    for |s| << w
    so vh and ah are the derivatives low-passed with bandwidth about w; ramps are followed
    without error in xh and vh, parabolas without error in all three (type-3 observer).

    Discretisation: between two samples the position is taken as the straight line joining them
    (first-order hold). The response to a ramp of slope s is the particular solution
    (x(t), s, 0), so the update is exact:
        xi(t_k) = (x_k, s, 0) + Phi(h) [xi(t_{k-1}) - (x_{k-1}, s, 0)],   s = (x_k - x_{k-1})/h
    with Phi(h) = exp(F h) = exp(-w h) (I + M h + M^2 h^2 / 2), M = F + w I nilpotent
    (F has the triple eigenvalue -w). Stable for every h > 0 and every w > 0.

    Initial condition: `reset(x0, v0)` sets (xh, vh, ah) = (x0, v0, 0); by default the first
    sample with zero velocity and acceleration (the stage is assumed at rest at start).
    """

    def __init__(self, omega: float):
        if not (omega > 0.0 and math.isfinite(omega)):
            raise ParameterError(f"omega_d = {omega!r} rad/s must be positive and finite")
        self.omega = float(omega)
        self._h = None
        self._phi = None
        self.initialised = False
        self.x_hat = self.v_hat = self.a_hat = 0.0
        self._x_prev = 0.0

    def reset(self, x0: float, v0: float = 0.0) -> None:
        self.x_hat, self.v_hat, self.a_hat = float(x0), float(v0), 0.0
        self._x_prev = float(x0)
        self.initialised = True

    def _transition(self, h: float):
        if h == self._h:
            return self._phi
        w = self.omega
        # M = F + w I, F = [[-3w, 1, 0], [-3w^2, 0, 1], [-w^3, 0, 0]]
        M = ((-2.0 * w, 1.0, 0.0),
             (-3.0 * w * w, w, 1.0),
             (-w * w * w, 0.0, w))
        # M^2 added left to right from 0.0: what sum() did up to Python 3.11 (3.12 compensates), and the C twin
        M2 = tuple(tuple(0.0 + M[i][0] * M[0][j] + M[i][1] * M[1][j] + M[i][2] * M[2][j] for j in range(3))
                   for i in range(3))
        e = math.exp(-w * h)
        phi = tuple(tuple(e * ((1.0 if i == j else 0.0) + M[i][j] * h + 0.5 * M2[i][j] * h * h)
                          for j in range(3)) for i in range(3))
        self._h, self._phi = h, phi
        return phi

    def update(self, x: float, h: float) -> None:
        """Incorporate the sample x taken h seconds after the previous one."""
        if not self.initialised:
            self.reset(x)
            return
        s = (x - self._x_prev) / h
        d0 = self.x_hat - self._x_prev
        d1 = self.v_hat - s
        d2 = self.a_hat
        p = self._transition(h)
        self.x_hat = x + p[0][0] * d0 + p[0][1] * d1 + p[0][2] * d2
        self.v_hat = s + p[1][0] * d0 + p[1][1] * d1 + p[1][2] * d2
        self.a_hat = p[2][0] * d0 + p[2][1] * d1 + p[2][2] * d2
        self._x_prev = x


# ---- impedance error pieces -------------------------------------------------------------------
class ImpedanceError:
    """Impedance errors for a constant desired position x_d (so x_d' = x_d'' = 0).

        e_p = x - x_d,  e_f = f - f_ref                                           (3)
        eps     = m_i dde_p + c_i de_p + k_i e_p + k_f e_f        impedance error  (16), general (3)
        eps_bar = dde_p + C_i de_p + K_i e_p + K_f e_f            augmented error  (17)
        de_l    = K_f e_f + K_i e_p - B_i e_l                     filtered error   (42), with K_i e_p
        z       = de_p + e_l                                                       (18)

    With B_i = C_i, z' + C_i z = dde_p + C_i de_p + K_i e_p + K_f e_f = eps_bar exactly, which is
    (18); with B_i != C_i the identity fails by (C_i - B_i) e_l. So B_i is not a free gain: it is
    C_i = c_i / m_i. With k_i = 0 this is the paper's (15)-(18), (42).

    Initial condition: e_l(0) = 0.
    """

    def __init__(self, p: dict):
        self.x_d = p["x_d"]
        self.C_i = p["c_i"] / p["m_i"]
        self.K_i = p["k_i"] / p["m_i"]
        self.K_f = p["k_f"] / p["m_i"]
        self.B_i = self.C_i  # required by (18), see above
        self.e_l = 0.0

    def reset(self) -> None:
        self.e_l = 0.0

    def errors(self, x: float, f: float, f_ref: float):
        """(e_p, e_f, de_l) at the current sample, with the current filter state e_l."""
        e_p = x - self.x_d                                   # (3)
        e_f = f - f_ref                                      # (3)
        de_l = self.K_f * e_f + self.K_i * e_p - self.B_i * self.e_l  # (42)
        return e_p, e_f, de_l

    def eps_bar(self, e_p: float, de_p: float, dde_p: float, e_f: float) -> float:
        return dde_p + self.C_i * de_p + self.K_i * e_p + self.K_f * e_f  # (17)

    def advance(self, e_p: float, e_f: float, h: float) -> None:
        """Exact ZOH update of e_l over [t_k, t_k + h) with e_p, e_f held."""
        self.e_l = first_order_step(self.e_l, self.B_i, self.K_f * e_f + self.K_i * e_p, h)  # (42)


def may_integrate(u_un: float, *effects: float) -> bool:
    """Conditional integration: while the unsaturated u_un exceeds u_max, an integrator's update is
    kept only if none of its effects du on u (du/d(state) times the increment) points further into
    saturation, du u_un <= 0."""
    for du in effects:
        if not du * u_un <= 0.0:
            return False
    return True


class LawBase:
    """The set-up and the step every impedance law shares: validated parameters, the impedance-error
    pieces (3), (16)-(18), (42), the differentiator and its start from the first sample, the
    saturation and the conditional integration of the law's integrators.

    A law names itself and its module's validate() in its class header,
    `class PIDC(LawBase, name=NAME, validate=validate)`, and implements `reset_states()` and
    `control(h, x, v, f, f_ref)`, its own equations: from the sample and the velocity estimate v it
    returns the unsaturated u and the tentative integrator updates over [t_k, t_k + h), each
    `(attribute, new value, (du, ...))` with the update's effects du on u; it clears `_first` when
    its own first-step initialisation is done, and runs its filters (they always run).
    `setup()` computes what derives once from the parameters; `adapt(h)` updates the adaptive
    gains (frozen while saturated).
    """

    NAME = None
    validate = None

    def __init_subclass__(cls, name: str | None = None, validate=None, **kwargs):
        super().__init_subclass__(**kwargs)
        if name is not None:
            cls.NAME = name
        if validate is not None:
            cls.validate = staticmethod(validate)

    def __init__(self, params: dict):
        self.p = type(self).validate(params)
        self.imp = ImpedanceError(self.p)
        self.diff = Differentiator(self.p["omega_d"])
        self.setup()
        self.reset()

    def setup(self) -> None:
        """Quantities derived once from the parameters (a law overrides it if it has any)."""

    def reset(self, v0: float = 0.0) -> None:
        """Forget all states; the next `step` initialises from its sample (velocity estimate v0)."""
        self._v0 = float(v0)
        self._first = True
        self._h_prev = None
        self.diff.initialised = False
        self.imp.reset()
        self.u = self.u_unsat = 0.0
        self.saturated = False
        self.reset_states()

    def reset_states(self) -> None:  # pragma: no cover - every law overrides it
        raise NotImplementedError

    def sample(self, x: float) -> float:
        """Feed x(t_k) to the differentiator (its start at the first step); returns the velocity estimate."""
        if self._first:
            self.diff.reset(x, self._v0)
        else:
            self.diff.update(x, self._h_prev)
        return self.diff.v_hat

    def control(self, h: float, x: float, v: float, f: float, f_ref: float):  # pragma: no cover - every law overrides it
        raise NotImplementedError

    def adapt(self, h: float) -> None:
        """The adaptive gains' update over the step, while not saturated (a law overrides it if it has any)."""

    def step(self, h: float, x: float, f: float, f_ref: float) -> float:
        """u(t_k) from the samples at t_k, held over [t_k, t_k + h)."""
        check_step(h)
        u_un, updates = self.control(h, x, self.sample(x), f, f_ref)
        u_max = self.p["u_max"]
        saturated = abs(u_un) > u_max
        if saturated:
            for name, new, effects in updates:
                if may_integrate(u_un, *effects):
                    setattr(self, name, new)
        else:
            for name, new, _ in updates:
                setattr(self, name, new)
            self.adapt(h)
        self._h_prev = h
        u = saturate(u_un, u_max)
        self.u_unsat, self.u, self.saturated = u_un, u, saturated
        return u


class SlidingLaw(LawBase):
    """LawBase with the integral terminal sliding function (19) and the adaptive gain K_s^ of BCITSMC
    and ITSMC (C twin: usm_Sliding and USM_ADAPTIVE_GAIN of controller_fmu/c/common.h):

        z = de_p + e_l                                                                  (18)
        sigma = k_1 (z - z(0)) + int (z + k_2 sig(z)^rho) dt                            (19)
        K_s^' = Proj_[K_s_min, K_s_max]( gamma k_1/m_n |s| )                          (33), (41)

    with z(0) the first step's z (sigma(0) = 0: the law starts on the manifold) and s the law's
    signal named by `ADAPTED_BY` (BCITSMC's eps (33), ITSMC's sigma (41)). A law calls `sliding` and
    `sliding_update` in its `control()` and sets its own states in `reset_signals()`; the states z0,
    I_s (int (z + k_2 sig(z)^rho) dt) and K_s_hat are this class's.
    """

    ADAPTED_BY = None

    def setup(self) -> None:
        self.B_i = self.imp.B_i

    def reset_states(self) -> None:
        self.z0 = 0.0
        self.I_s = 0.0      # int (z + k_2 sig(z)^rho) dt, part of (19)
        self.K_s_hat = self.p["K_s0"]
        self.reset_signals()

    def reset_signals(self) -> None:  # pragma: no cover - every sliding law overrides it
        raise NotImplementedError

    def sliding(self, v: float, e_l: float):
        """(z, sig(z)^rho, sigma) at the sample; z(0) taken at the first step."""
        p = self.p
        z = v + e_l                                             # (18)
        if self._first:
            self.z0 = z
            self._first = False
        sz = sig(z, p["rho"])
        return z, sz, p["k_1"] * (z - self.z0) + self.I_s      # (19)

    def sliding_update(self, h: float, z: float, sz: float):
        """The tentative update of I_s over [t_k, t_k + h); du/dI_s < 0 in both laws, so its effect
        on u has the sign of -(new - old)."""
        I_s = self.I_s + h * (z + self.p["k_2"] * sz)           # (19)
        return "I_s", I_s, (-(I_s - self.I_s),)

    def adapt(self, h: float) -> None:
        p = self.p
        s = getattr(self, self.ADAPTED_BY)
        self.K_s_hat = project(self.K_s_hat + h * p["gamma"] * p["k_1"] / p["m_n"] * abs(s),
                               p["K_s_min"], p["K_s_max"])      # (33), (41)


# ---- the common parameter table -----------------------------------------------------------------
_NOM = ("estimate: the designer's nominal model of (2) from the data sheet alone, deliberately not the plant's "
        "(Assumption 2; docs/parameter-sources.md): ")

#: the nominal model equal to the plant's defaults (parameter set nominal_exact.ssv): the earlier rounds' choice
EXACT_NOMINAL = {"m_n": 0.05, "c_n": 6.0, "k_n": 10.0, "b_n": 0.2}


def common_parameters(**starts) -> tuple:
    """The common parameters of every controller; `starts` overrides start values and sources,
    e.g. common_parameters(k_i=(3947.61, "paper: Table II, PIDC and SMCC"))."""
    table = [
        Var("m_n", PARAMETER, "kg", 0.04, "nominal moving mass m_n of model (2)",
            _NOM + "the stage's ~40 g without the tool and the sensor; the plant's 0.05 kg is 25 % more",
            lo=0.0, lo_open=True),
        Var("c_n", PARAMETER, "N.s/m", 5.0, "nominal damping c_n of model (2)",
            _NOM + "stall force / no-load speed = 2 N / 0.4 m/s; the plant's 6 N s/m is 20 % more", lo=0.0),
        Var("k_n", PARAMETER, "N/m", 0.0, "nominal stiffness k_n of model (2)",
            _NOM + "the stage has no spring; the plant's 10 N/m (cable, preload) is not in the designer's model",
            lo=0.0),
        Var("b_n", PARAMETER, "N/V", 0.2, "nominal electromechanical ratio b of model (2)",
            _NOM + "2 N stall force at 10 V, as the plant's", lo=0.0, lo_open=True),
        Var("m_i", PARAMETER, "kg", 1.0, "target impedance inertia m_i (3)",
            "assumption: the paper gives no m_i; k_i = 3947.61 ~ (2 pi 10)^2 = 3947.84 reads as a ~10 Hz impedance if m_i = 1 kg",
            lo=0.0, lo_open=True),
        Var("c_i", PARAMETER, "N.s/m", 700.0, "target impedance damping c_i (3); C_i = c_i/m_i = B_i",
            "estimate: zeta ~0.7 for s^2 + C_i s + K_i + K_f k~_e in contact, "
            "sqrt(3947.61 + 1000 * 250) ~ 504 rad/s (docs/controllers.md)", lo=0.0, lo_open=True),
        Var("k_i", PARAMETER, "N/m", 0.0, "target impedance stiffness k_i (3); 0 gives zero static force error (14)",
            "paper: k_i = 0 for BCITSMC and ITSMC (Table II, Remark 4)", lo=0.0),
        Var("k_f", PARAMETER, "1", 1000.0, "force-error weight k_f of the target impedance (3) [N/N]",
            "estimate: k_f k~_e >> k_i so that the static error (14) with Table II's k_i = 3947.61 is "
            "~2 mN at 0.1 N (k~_e ~250 N/m); the same impedance for all laws (docs/controllers.md)",
            lo=0.0, lo_open=True),
        Var("x_d", PARAMETER, "m", 0.0, "desired position x_d of the target impedance (3), constant",
            "estimate: the membrane surface x_e = 0 (only matters when k_i > 0)"),
        Var("u_max", PARAMETER, "V", 10.0, "actuator limit: |u| <= u_max",
            "datasheet: PI M-663 analog driver takes +/-10 V (docs/parameter-sources.md)", lo=0.0, lo_open=True),
        Var("omega_d", PARAMETER, "rad/s", 2500.0,
            "bandwidth of the differentiator (triple pole) estimating velocity and acceleration from x",
            "measured: at the ~100 Hz of the saturated limit cycles the velocity estimate lags by 33 deg "
            "(acceleration 95 deg) with 1000 rad/s, by 5 deg (42 deg) with 2500 rad/s; one 1 ms sample is 36 deg. "
            "2500 rad/s (0.8 x Nyquist at 1 ms) removed the Jacobi/kick limit cycles of BCITSMC and SMCC at no "
            "nominal cost (docs/robustness.md); 300 rad/s left a lag-induced limit cycle of BCITSMC",
            lo=0.0, lo_open=True),
    ]
    names = {v.name for v in table}
    for name in starts:
        if name not in names:
            raise KeyError(name)
    out = []
    for v in table:
        if v.name in starts:
            start, source = starts[v.name]
            v = Var(v.name, v.causality, v.unit, float(start), v.description, source,
                    v.lo, v.hi, v.lo_open, v.hi_open, v.type)
        out.append(v)
    return tuple(out)


#: the source of a pre-tuning design value
DESIGN_ESTIMATE = "estimate: pre-tuning design value (docs/controllers.md)"

#: k_i of the paper's PIDC and SMCC
PAPER_K_I = (3947.61, "paper: Table II, k_i = 3947.61 for PIDC and SMCC")


def sliding_parameters() -> tuple:
    """The parameters of the integral terminal sliding function (19) (BCITSMC, ITSMC)."""
    return (
        Var("k_1", PARAMETER, "s", 0.01, "sliding function gain k_1 (19): time constant of z on the manifold",
            DESIGN_ESTIMATE, lo=0.0, lo_open=True),
        Var("k_2", PARAMETER, "(m/s)^(1-rho)", 0.05, "sliding function gain k_2 (19) of sig(z)^rho",
            DESIGN_ESTIMATE, lo=0.0, lo_open=True),
        Var("rho", PARAMETER, "1", 0.5,
            "sliding function exponent rho (19); finite-time convergence (20) needs 0 < rho < 1",
            "derived: (20) is finite only for 0 < rho < 1 (docs/controllers.md); the paper prints 1 < rho < 2",
            lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    )


def adaptive_gain_parameters(unit: str, equation: str, gamma: float, K_s_max: tuple, K_s0: float) -> tuple:
    """The parameters of the adaptive gain K_s^ (unit `unit`, adapted by `equation`, e.g. "(33)") inside
    the projection (41): the gain gamma, the bounds K_s_min = 0 and K_s_max = (value, source), the start K_s0."""
    return (
        Var("gamma", PARAMETER, "N.kg/(m.s2)", gamma, f"adaptation gain gamma {equation}; 0 keeps K_s^ = K_s0",
            DESIGN_ESTIMATE, lo=0.0),
        Var("K_s_min", PARAMETER, unit, 0.0, "lower projection bound of K_s^ (41)", DESIGN_ESTIMATE, lo=0.0),
        Var("K_s_max", PARAMETER, unit, K_s_max[0], "upper projection bound of K_s^ (41)", K_s_max[1], lo=0.0),
        Var("K_s0", PARAMETER, unit, K_s0, f"initial value of the adaptive gain K_s^ {equation}", DESIGN_ESTIMATE,
            lo=0.0),
    )


#: The tuned default gains of every law (one place: tuned.json beside this module, shipped in the FMUs).
TUNED_FILE = Path(__file__).with_name("tuned.json")


def tuned(table: tuple, law: str) -> tuple:
    """The table with the law's tuned start values from tuned.json (none listed: the table as it is).
    Each tuned Var's source names the tuning command and the training objective before and after,
    and keeps the design value it replaced (docs/tuning.md)."""
    from dataclasses import replace
    entry = json.loads(TUNED_FILE.read_text()).get(law)
    if entry is None:
        return table
    values = entry["gains"]
    unknown = set(values) - {v.name for v in table}
    if unknown:
        raise KeyError(f"{TUNED_FILE.name}: tuned values for unknown parameters of {law}: {sorted(unknown)}")
    out = []
    for v in table:
        if v.name in values:
            v = replace(v, start=float(values[v.name]),
                        source=f"tuned: `{entry['command']}` ({entry['objective']} {entry['before'] * 1e3:.2f} -> "
                               f"{entry['after'] * 1e3:.2f} mN); design value {v.start:g} ({v.source})")
        out.append(v)
    return tuple(out)


def law_tables(name: str, parameters: tuple) -> tuple:
    """(DESIGN_PARAMETERS, PARAMETERS, VARIABLES) of an impedance law from its parameter table: the design
    values (kept for the analytic unit tests), the table with the gains tuned with the same optimiser
    and budget as every law (tuned.json, docs/tuning.md), and the inputs and output in front of it."""
    tuned_table = tuned(parameters, name)
    return parameters, tuned_table, io_variables() + tuned_table


def validator(parameters: tuple, *checks):
    """A law's validate(values) from its declaration: the table's ranges (check_values, defaults filled
    in), then each cross check in order; raises ParameterError. The C twin is <L>_check (the ranges are
    the FMI layer's), generated from `validate.checks` and each check's `c_twin`
    (usmforce.tools.native_sources.law_check)."""
    def validate(values: dict) -> dict:
        """Full parameter dict (defaults filled in), range- and cross-checked; raises ParameterError."""
        p = check_values(parameters, values)
        for check in checks:
            check(p)
        return p
    validate.checks = checks
    return validate


def c_twin(function: str, *params: str):
    """Names a cross check's C twin in controller_fmu/c/common.h: function(p->params..., msg, n), 0 if
    admissible, else 1 and the same ParameterError text."""
    def mark(check):
        check.c_twin = (function, params)
        return check
    return mark


@c_twin("usm_check_common", "c_i", "m_i")
def check_common(p: dict) -> None:
    """Cross checks shared by all laws (single-parameter ranges are in the tables)."""
    # c_i > 0, m_i > 0 are table ranges; B_i = C_i > 0 then keeps the filter (42) stable.
    if p["c_i"] / p["m_i"] <= 0.0:
        raise ParameterError(f"c_i/m_i = {p['c_i'] / p['m_i']!r} must be positive (B_i = C_i, filter (42))")


@c_twin("usm_check_adaptive_bounds", "K_s_min", "K_s_max", "K_s0")
def check_adaptive_bounds(p: dict) -> None:
    """The projection bounds of the adaptive gain (41): K_s_min <= K_s0 <= K_s_max."""
    if p["K_s_min"] > p["K_s_max"]:
        raise ParameterError(f"K_s_min = {p['K_s_min']!r} must not exceed K_s_max = {p['K_s_max']!r}")
    if not (p["K_s_min"] <= p["K_s0"] <= p["K_s_max"]):
        raise ParameterError(f"K_s0 = {p['K_s0']!r} must lie in [K_s_min, K_s_max] = "
                             f"[{p['K_s_min']!r}, {p['K_s_max']!r}]")


def check_step(h: float) -> None:
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"sample time h = {h!r} s must be positive and finite")


def io_variables() -> tuple:
    """Inputs and output shared by all four controllers (DESIGN: one interface for all)."""
    return (
        Var("x", INPUT, "m", 0.0, "measured position (encoder)"),
        Var("f", INPUT, "N", 0.0, "measured contact force"),
        Var("f_ref", INPUT, "N", 0.0, "force reference"),
        Var("u", OUTPUT, "V", 0.0, "drive command, |u| <= u_max"),
    )
