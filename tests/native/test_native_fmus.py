"""The native (C99) FMUs against the pythonfmu FMUs, bit for bit (issue 15; docs/native.md).

Both flavours run side by side through FMPy on the same inputs; every output is compared at every
step as IEEE-754 bit patterns (no tolerance), and a mismatch names the variable and the step:
- (a) the paper loop (ForceReference -> each law -> USMPlant, Gauss-Seidel as the native C host
  runs it) over one S-curve period, and random excitation of every model on its own (plant with
  every effect on and off, several seeds, sub-stepping, variable step sizes; reference shapes;
  controllers through saturation); the outputs read in Initialization Mode too;
- (b) invalid parameters, inputs and steps: the native FMU returns fmi2Error (the pythonfmu one
  fmi2Fatal) and logs the same message;
- (c) a run restored from a saved, serialised and deserialised FMU state (in the same and in a
  fresh instance) continues bit for bit;
- (d) fmpy's validate_fmu finds no problem; the modelDescription has the pythonfmu FMU's model,
  variables, units and structure (the shipped sources compiled on their own: test_source_build.py;
  the reproducible build: tests/ux/test_reproducible_build.py);
- (e) the native FMUs run in the C host tests/native/fmi_host.c with no Python in its process
  (no --libpython, an empty environment) and give the same rows.
The FMUs of both flavours are the checkout's build (`usmforce build`, which `make test` runs first):
fmus/native/*.fmu and fmus/*.fmu.

Where this holds: bit-equality of the C and the Python code holds on one machine, where both call the same
libm in processes on the same glibc code path (linux64 here; with FMA or without, not across the two, nor
across platforms: docs/native.md "Across platforms").
"""
from __future__ import annotations

import ctypes
import math
import random
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2String,
                       fmi2ValueReference)
from fmpy.validation import validate_fmu

from conftest import fmi_host_loop_args, fmu_path, laws, native_fmu_path

HOST_SRC = Path(__file__).resolve().parent / "fmi_host.c"
H = 1e-3
OK, ERROR, FATAL = 0, 3, 4
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")

_LIBC = ctypes.CDLL(None)
_LIBC.calloc.restype = ctypes.c_void_p
_LIBC.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_LIBC.free.argtypes = [ctypes.c_void_p]
_KEEP = []   # pythonfmu instances after fmi2Fatal: no further FMI call, never unloaded


MODELS = ["USMPlant", "ForceReference"] + laws()


# ---- fixtures ------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def native() -> dict:
    """Every native FMU of the checkout's build (fmus/native, `usmforce build`): model -> path."""
    return {m: native_fmu_path(m) for m in MODELS}


@pytest.fixture(scope="session")
def host(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("host") / "fmi_host"
    proc = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-o", str(exe), str(HOST_SRC), "-ldl"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"compiling {HOST_SRC.name} failed:\n{proc.stderr}"
    return exe


@pytest.fixture()
def unzip_dir(tmp_path):
    counter = iter(range(10 ** 6))
    return lambda: tmp_path / f"fmu{next(counter)}"


# ---- one FMU through FMPy, raw calls (the FMU's own status, no wrapper in between) ----------------
class Fmu:
    def __init__(self, path: Path, where: Path, name: str = "dut"):
        with zipfile.ZipFile(path) as zf:
            zf.extractall(where)
        self.path = path
        self.md = read_model_description(str(where / "modelDescription.xml"))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str]] = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(where),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_LIBC.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(_LIBC.free)
        self._cb = cb
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.c = self.fmu.component
        f = self.fmu._functions
        self._set_real, self._get_real, self._set_int = f["fmi2SetReal"], f["fmi2GetReal"], f["fmi2SetInteger"]
        self._do_step = f["fmi2DoStep"]
        self._f = f
        self.fatal = False

    def _log(self, env, instance, status, category, message):
        self.messages.append((STATUS[status], message.decode() if message else ""))

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s in ("error", "fatal") and "Fatal py exception" not in m]

    def vr(self, names):
        return (fmi2ValueReference * len(names))(*[self.vars[n].valueReference for n in names])

    def set(self, name: str, value) -> int:
        v = self.vars[name]
        if v.type == "Integer":
            s = self._set_int(self.c, self.vr([name]), 1, (fmi2Integer * 1)(int(value)))
        else:
            s = self._set_real(self.c, self.vr([name]), 1, (fmi2Real * 1)(float(value)))
        self.fatal |= s == FATAL
        return s

    def set_all(self, values: dict) -> None:
        for n, v in values.items():
            assert self.set(n, v) == OK, (self.path.name, n, v, self.messages)

    def get(self, names) -> list:
        buf = (fmi2Real * len(names))()
        s = self._get_real(self.c, self.vr(names), len(names), buf)
        self.fatal |= s == FATAL
        assert s == OK, (self.path.name, names, self.messages)
        return list(buf)

    def call(self, name: str, *args) -> int:
        s = self._f[name](self.c, *args)
        self.fatal |= s == FATAL
        return s

    def enter_init(self, t0: float = 0.0) -> None:
        assert self.call("fmi2SetupExperiment", 0, 0.0, t0, 0, 0.0) == OK
        assert self.call("fmi2EnterInitializationMode") == OK

    def step(self, t: float, h: float) -> int:
        s = self._do_step(self.c, t, h, 1)
        self.fatal |= s == FATAL
        return s

    def free(self) -> None:
        if self.fatal:
            _KEEP.append(self)
            return
        self.call("fmi2Terminate")
        self._f["fmi2FreeInstance"](self.c)
        self.fmu.freeLibrary()


def outputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "output"]


def inputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "input"]


def assert_bits_equal(what: str, names, py_rows, c_rows, times=None) -> None:
    """Every value equal as a bit pattern; else name the first differing variable and step."""
    a = np.asarray(py_rows, dtype=np.float64)
    b = np.asarray(c_rows, dtype=np.float64)
    assert a.shape == b.shape, f"{what}: {a.shape} rows x columns (pythonfmu) vs {b.shape} (native)"
    diff = a.view(np.uint64) != b.view(np.uint64)
    if diff.any():
        k, j = (int(i) for i in np.argwhere(diff)[0])
        when = "" if times is None else f" (t = {times[k]!r} s)"
        pytest.fail(f"{what}: {names[j]} differs first at step {k}{when}: pythonfmu {float(a[k, j])!r}, native {float(b[k, j])!r} "
                    f"({int(diff.sum())} values differ)")


# ---- Gauss-Seidel loop, exactly as tests/native/fmi_host.c runs it --------------------------------
def gauss_seidel(fmus: list, links: list[dict], series: list[dict], steps: int, h, t0: float = 0.0,
                 jacobi: bool = False):
    """fmus in order; links[i]: input -> (j, output of FMU j); series[i]: input -> values per step.
    h: a float or one step size per step. Row 0 after initialisation, row k+1 after step k.
    Gauss-Seidel as tests/native/fmi_host.c (each FMU reads the latest outputs), or Jacobi (every
    FMU reads the outputs of the previous communication point)."""
    outs = [outputs(f.md) for f in fmus]
    latest = [f.get(o) for f, o in zip(fmus, outs)]
    rows = [sum(latest, [])]
    hs = [h] * steps if isinstance(h, float) else list(h)
    t = t0
    for k in range(steps):
        tk = t0 + k * h if isinstance(h, float) else t
        source = [list(v) for v in latest] if jacobi else latest
        for i, f in enumerate(fmus):
            for name, (j, src) in links[i].items():
                assert f.set(name, source[j][outs[j].index(src)]) == OK, f.messages
            for name, values in series[i].items():
                assert f.set(name, values[k]) == OK, f.messages
            status = f.step(tk, hs[k])
            assert status == OK, f"{f.path.name} step {k}: status {status}: {f.messages[-3:]}"
            latest[i] = f.get(outs[i])
        rows.append(sum(latest, []))
        t = tk + hs[k]
    return [f"{fmus[i].md.modelName}.{o}" for i in range(len(fmus)) for o in outs[i]], rows


def open_pair(model: str, native: dict, unzip_dir, name: str = "dut"):
    return Fmu(fmu_path(model), unzip_dir(), name), Fmu(native[model], unzip_dir(), name)


# ---- (a) the paper loop ----------------------------------------------------------------------------
PAPER_STEPS = 2000   # one period of the 0.5 Hz S-curve at h = 1 ms


def _membrane(layers: int) -> dict:
    from usmforce.plant import stage
    return stage.membrane(layers)


# scenario -> (plant parameters, reference parameters, steps, Jacobi); the paper's settings
# (scenarios/paper/base.toml, suites/table2.toml, paper/fig7_contact.toml)
PAPER = {
    "table2_0.5Hz_gauss_seidel": (lambda: {}, {}, PAPER_STEPS, False),
    "table2_1Hz_3layers_jacobi": (lambda: _membrane(3), {"frequency": 1.0}, 1000, True),
    "fig7_contact_from_free_space": (lambda: {"x0": -0.001}, {"shape": 0, "preload": 0.1, "amplitude": 0.0},
                                     1500, False),
}


def paper_loop(law: str, paths: dict, unzip_dir, steps: int, plant: dict = None, ref: dict = None,
               jacobi: bool = False):
    fmus = [Fmu(paths[law], unzip_dir(), "controller"), Fmu(paths["USMPlant"], unzip_dir(), "plant"),
            Fmu(paths["ForceReference"], unzip_dir(), "reference")]
    fmus[1].set_all(plant or {})
    fmus[2].set_all(ref or {})
    for f in fmus:
        f.enter_init(0.0)
        assert f.call("fmi2ExitInitializationMode") == OK, f.messages
    links = [{"x": (1, "x"), "f": (1, "f"), "f_ref": (2, "f_ref")}, {"u": (0, "u")}, {}]
    try:
        return gauss_seidel(fmus, links, [{}, {}, {}], steps, H, jacobi=jacobi)
    finally:
        for f in fmus:
            f.free()


@pytest.mark.parametrize("scenario", list(PAPER))
@pytest.mark.parametrize("law", laws())
def test_paper_loop_is_bit_identical(law, scenario, native, unzip_dir):
    plant, ref, steps, jacobi = PAPER[scenario]
    plant = plant()
    py = {m: fmu_path(m) for m in (law, "USMPlant", "ForceReference")}
    names, rows_py = paper_loop(law, py, unzip_dir, steps, plant, ref, jacobi)
    _, rows_c = paper_loop(law, native, unzip_dir, steps, plant, ref, jacobi)
    assert_bits_equal(f"{scenario} {law}", names, rows_py, rows_c, [k * H for k in range(steps + 1)])
    rows = np.asarray(rows_c)
    assert np.ptp(rows[:, names.index(f"{law}.u")]) > 0.1, f"{law}: the loop never moved u: not a test of the law"
    if scenario.startswith("fig7"):   # the approach: out of contact first, in contact at the end
        f_true = rows[:, names.index("USMPlant.f_true")]
        assert f_true[0] == 0.0 and f_true[-1] > 0.05


# ---- (a) random excitation, each model on its own ----------------------------------------------
def run_single(f: Fmu, params: dict, series: dict, hs: list, t0: float = 0.0):
    """Parameters set, outputs in Initialization Mode, after it, then after every step."""
    f.set_all(params)
    f.enter_init(t0)
    names = outputs(f.md)
    rows = [f.get(names)]                                # the preview (Initialization Mode)
    assert f.call("fmi2ExitInitializationMode") == OK, f.messages
    rows.append(f.get(names))
    assert_bits_equal(f"{f.path.name}: outputs in Initialization Mode vs after it", names, rows[:1], rows[1:2])
    t = t0
    for k, h in enumerate(hs):
        for n, values in series.items():
            assert f.set(n, values[k]) == OK, f.messages
        status = f.step(t, h)
        assert status == OK, f"{f.path.name} step {k}: status {status}: {f.messages[-3:]}"
        rows.append(f.get(names))
        t = t + h
    return names, rows


def held_random(rng: random.Random, n: int, lo: float, hi: float, hold=(1, 40)) -> list:
    out = []
    while len(out) < n:
        out += [rng.uniform(lo, hi)] * rng.randint(*hold)
    return out[:n]


PLANT_CASES = {
    "defaults": ({}, 0),
    "seed7_h0.5ms_substeps": ({"seed": 7, "h_max": 1e-4, "f_d_max": 0.05, "f_d_fmax": 3.0}, 1),
    "plain_rk4": ({"F_c": 0.0, "F_s": 0.0, "f_h_max": 0.0, "f_d_max": 0.0, "f_noise": 0.0, "adc_bits": 0,
                   "x_resolution": 0.0}, 2),
    "seed123456_strong_hysteresis": ({"seed": 123456, "f_h_max": 0.1, "x_h": 2e-6, "n": 2.0, "c_e": 3e3,
                                      "adc_bits": 12, "f_noise": 5e-3}, 3),
    "variable_steps": ({"seed": 99}, 4),
    "drive_lag_and_dead_band_no_filter": ({"tau_u": 2e-3, "u_db": 0.4, "f_filter": 0.0}, 5),
    "ideal_drive_and_sensor_chain": ({"tau_u": 0.0, "f_filter": 0.0}, 6),
    "fast_filter_fine_steps": ({"f_filter": 450.0, "h_max": 1e-4, "tau_u": 1e-4, "u_db": 1.0}, 7),
}


@pytest.mark.parametrize("case", list(PLANT_CASES))
def test_plant_random_excitation_is_bit_identical(case, native, unzip_dir):
    params, seed = PLANT_CASES[case]
    rng = random.Random(seed)
    n = 1500
    hs = [H] * n if case != "variable_steps" else [rng.choice([1e-4, 3e-4, 1e-3, 2.5e-3]) for _ in range(n)]
    u = held_random(rng, n, -1.0, 2.2)
    runs = []
    for path in (fmu_path("USMPlant"), native["USMPlant"]):
        f = Fmu(path, unzip_dir())
        try:
            runs.append(run_single(f, params, {"u": u}, hs))
        finally:
            f.free()
    (names, rows_py), (_, rows_c) = runs
    assert_bits_equal(f"USMPlant {case}", names, rows_py, rows_c)
    x = np.asarray(rows_c)[:, names.index("x_true")]
    assert np.ptp(x) > 1e-5, "the stage never moved: not a test of the integrator"


REFERENCE_CASES = {
    "scurve_default": ({}, 0.0),
    "scurve_1Hz_late_start_t0": ({"frequency": 1.0, "t_start": 0.3, "amplitude": -0.07}, 0.25),
    "ramp": ({"shape": 2, "frequency": 2.0, "t_start": 0.1}, 0.0),
    "step": ({"shape": 1, "t_start": 0.05}, 0.0),
    "constant": ({"shape": 0, "preload": 0.2}, 0.0),
}


@pytest.mark.parametrize("case", list(REFERENCE_CASES))
def test_reference_is_bit_identical(case, native, unzip_dir):
    params, t0 = REFERENCE_CASES[case]
    rng = random.Random(5)
    hs = [rng.choice([1e-4, 7e-4, 1e-3, 3e-3]) for _ in range(1500)]
    runs = []
    for path in (fmu_path("ForceReference"), native["ForceReference"]):
        f = Fmu(path, unzip_dir())
        try:
            runs.append(run_single(f, params, {}, hs, t0))
        finally:
            f.free()
    (names, rows_py), (_, rows_c) = runs
    assert_bits_equal(f"ForceReference {case}", names, rows_py, rows_c)


@pytest.mark.parametrize("law", laws())
def test_controller_random_excitation_is_bit_identical(law, native, unzip_dir):
    rng = random.Random(law)
    n = 1500
    x0 = 3.7e-4
    x, f, f_ref = [], [], []
    xv = x0
    for k in range(n):
        xv += rng.gauss(0.0, 2e-6) + (3e-7 if rng.random() < 0.3 else 0.0)
        x.append(round(xv / 3e-7) * 3e-7)
        f.append(0.05 + 0.08 * math.sin(k * 7e-3) + rng.gauss(0.0, 2e-3) + (0.3 if 700 < k < 760 else 0.0))
        f_ref.append(0.05 + 0.1 * (0.5 - 0.5 * math.cos(k * 3e-3)))
    series = {"x": x, "f": f, "f_ref": f_ref}
    hs = [H] * 1000 + [rng.choice([5e-4, 1e-3, 2e-3]) for _ in range(n - 1000)]
    runs = []
    for path in (fmu_path(law), native[law]):
        fm = Fmu(path, unzip_dir())
        try:
            runs.append(run_single(fm, {}, series, hs))
        finally:
            fm.free()
    (names, rows_py), (_, rows_c) = runs
    assert_bits_equal(f"{law} random excitation", names, rows_py, rows_c)
    u = np.asarray(rows_c)[:, 0]
    assert np.ptp(u) > 1.0


# ---- (b) invalid values: fmi2Error and the pythonfmu FMU's message ---------------------------------
def bad_values(model: str) -> list:
    """(parameter, value) pairs each violating the parameter's own range, one per kind."""
    from usmforce.builder.native_sources import specs
    table = next(s.variables for s in specs(include_missing=True) if s.model == model)
    params = [v for v in table if v.causality == "parameter"]
    out = []
    lo = next((v for v in params if v.lo is not None and v.type == "Real"), None)
    if lo is not None:
        out.append((lo.name, lo.lo if lo.lo_open else lo.lo - 1.5))
    hi = next((v for v in params if v.hi is not None and v.type == "Real"), None)
    if hi is not None:
        out.append((hi.name, hi.hi * 2.0 + 0.25 if hi.hi else 0.125))
    ints = [v for v in params if v.type == "Integer" and v.hi is not None]
    if ints:
        out.append((ints[0].name, int(ints[0].hi) + 1))
    real = next(v for v in params if v.type == "Real")
    out += [(real.name, math.nan), (real.name, -math.inf)]
    return out


BAD = [(m, name, value) for m in MODELS for name, value in bad_values(m)]


@pytest.mark.parametrize("model,name,value", BAD, ids=[f"{m}.{n}={v!r}" for m, n, v in BAD])
def test_invalid_parameter_gives_fmi2error_and_the_same_message(model, name, value, native, unzip_dir):
    py, c = open_pair(model, native, unzip_dir)
    try:
        for f in (py, c):   # values are read from Initialization Mode on (FMI 2.0 section 4.2.4)
            f.enter_init()
        start = c.get([name])[0] if c.vars[name].type == "Real" else None
        s_py, s_c = py.set(name, value), c.set(name, value)
        assert s_py == FATAL, "pythonfmu 0.7.0 maps every exception to fmi2Fatal"
        assert s_c == ERROR, f"native: {STATUS[s_c]}, wanted error: {c.messages}"
        assert py.errors()[:1] == c.errors() and c.errors(), (py.messages, c.messages)
        assert c.errors()[0].startswith("dut: invalid parameter: ")
        if start is not None:
            assert c.get([name])[0] == start, "the refused value was stored"
        assert c.call("fmi2ExitInitializationMode") == OK, c.messages   # the instance goes on with the old value
    finally:
        py.free()
        c.free()


def range_probes(var) -> list:
    """Values around every bound of a table row, the non-finite ones and a few plain ones."""
    out = [math.nan, math.inf, -math.inf, -1e300, 1e300, -1.0, -0.0, 0.0, 5e-324, 1e-05, 0.1, 1.0, 123456.789,
           1e16, 2.5e-7]
    for bound in (var.lo, var.hi):
        if bound is not None:
            out += [bound, math.nextafter(bound, -math.inf), math.nextafter(bound, math.inf), bound - 1.0,
                    bound + 1.0]
    if var.type == "Integer":
        out = [v for v in out if math.isfinite(v) and abs(v) < 2 ** 31 and v == int(v)]
    return out


@pytest.mark.parametrize("model", MODELS)
def test_every_range_message_equals_var_check(model, native, unzip_dir):
    """The native FMI layer's range check (usmf_check_var, the one range check of the C flavour) of every
    parameter around each of its bounds: refused with Var.check's message, byte for byte, or accepted when
    Var.check accepts the value (the same table, read from the Python variable table)."""
    from usmforce.builder.native_sources import specs
    table = next(s.variables for s in specs(include_missing=True) if s.model == model)
    c = Fmu(native[model], unzip_dir())
    try:
        c.enter_init()
        refused = 0
        for var in (v for v in table if v.causality == "parameter"):
            for value in range_probes(var):
                expected = var.check(value)
                del c.messages[:]
                status = c.set(var.name, value)
                got = c.errors()[0] if c.errors() else None
                assert (status, got) == ((ERROR, f"dut: invalid parameter: {expected}") if expected else (OK, None)), \
                    (var.name, value, status, c.messages)
                refused += expected is not None
        assert refused > 0
    finally:
        c.free()


def cross_checks(model: str) -> list:
    """Parameter sets each admissible value by value but refused by the model's validate()."""
    if model == "USMPlant":
        return [{"F_s": 0.01}, {"x0": 0.02}, {"x_min": 0.001, "x_max": -0.001}, {"F_c": 0.0}]
    from usmforce.builder.native_sources import specs
    names = {v.name: v for v in next(s.variables for s in specs(include_missing=True) if s.model == model)}
    out = []
    if "K_s_min" in names and "K_s_max" in names:
        out.append({"K_s_min": names["K_s_max"].start * 2.0 + 1.0})
    if "c_i" in names and "m_i" in names:
        out.append({"c_i": 5e-324, "m_i": 1e10})   # c_i / m_i underflows to 0 (check_common)
    return out


CROSS = [(m, values) for m in MODELS for values in cross_checks(m)]


@pytest.mark.parametrize("model,values", CROSS, ids=[f"{m}-{'-'.join(v)}" for m, v in CROSS])
def test_inconsistent_parameters_give_fmi2error_and_the_same_message(model, values, native, unzip_dir):
    py, c = open_pair(model, native, unzip_dir)
    try:
        py.set_all(values)
        c.set_all(values)
        py.enter_init()
        c.enter_init()
        # the preview (an output read in Initialization Mode) fails first, in both
        buf = (fmi2Real * 1)()
        vr = c.vr(outputs(c.md)[:1])
        s_py = py.call("fmi2GetReal", vr, 1, buf)
        s_c = c.call("fmi2GetReal", vr, 1, buf)
        assert (s_py, s_c) == (FATAL, ERROR), (py.messages, c.messages)
        assert c.errors() and py.errors()[:1] == c.errors(), (py.messages, c.messages)
        assert c.errors()[0].startswith("dut: invalid parameters: ")
        assert c.call("fmi2ExitInitializationMode") == ERROR
        assert c.errors()[-1] == c.errors()[0]
    finally:
        py.free()
        c.free()


@pytest.mark.parametrize("model", MODELS)
def test_bad_input_and_bad_steps_give_fmi2error_and_the_same_message(model, native, unzip_dir):
    """doStep before initialisation, a step size <= 0, a non-finite input, a step that raises."""
    checks = []
    for kind in ("before_init", "h0", "input", "raise"):
        py, c = open_pair(model, native, unzip_dir)
        try:
            statuses = []
            for f in (py, c):
                if kind == "before_init":
                    statuses.append(f.step(0.0, H))
                    continue
                f.enter_init()
                assert f.call("fmi2ExitInitializationMode") == OK
                if kind == "h0":
                    statuses.append(f.step(0.0, -0.0))
                elif kind == "input":
                    ins = inputs(f.md)
                    if not ins:
                        statuses.append(None)
                        continue
                    statuses.append(f.set(ins[-1], math.inf))
                elif kind == "raise":
                    if model == "USMPlant":   # diverges: pushed off the stage travel
                        f.set("u", -10.0)
                        st = OK
                        for k in range(200):
                            st = f.step(k * H, H)
                            if st != OK:
                                break
                        statuses.append(st)
                    elif model == "ForceReference":   # math.fmod(inf, T): ValueError
                        statuses.append(f.step(math.inf, H))
                    else:                             # check_step: h = inf
                        statuses.append(f.step(0.0, math.inf))
            if statuses[1] is None:
                continue
            assert statuses == [FATAL, ERROR], (kind, statuses, py.messages, c.messages)
            assert c.errors() and py.errors()[:1] == c.errors(), (kind, py.messages, c.messages)
            checks.append(kind)
        finally:
            py.free()
            c.free()
    assert "h0" in checks and "raise" in checks


# ---- (c) FMU state: save, serialise, deserialise, continue bit for bit ------------------------------
def _state_bytes(f: Fmu) -> bytes:
    st = f.fmu.getFMUstate()
    data = bytes(f.fmu.serializeFMUstate(st))
    f.fmu.freeFMUstate(st)
    return data


def _restore(f: Fmu, data: bytes) -> None:
    st = f.fmu.deSerializeFMUstate(data)
    f.fmu.setFMUstate(st)
    f.fmu.freeFMUstate(st)


@pytest.mark.parametrize("model", MODELS)
def test_restored_state_continues_bit_for_bit(model, native, unzip_dir):
    rng = random.Random(f"state-{model}")
    n1, n2 = 400, 400
    params = {"seed": 3, "f_d_max": 0.03} if model == "USMPlant" else {}
    first = Fmu(native[model], unzip_dir())
    second = Fmu(native[model], unzip_dir(), "other")
    try:
        first.set_all(params)
        ins = inputs(first.md)
        gen = {"u": lambda: rng.uniform(-0.5, 2.0), "x": lambda: 3.7e-4 + rng.gauss(0, 3e-6),
               "f": lambda: 0.05 + rng.gauss(0, 0.01), "f_ref": lambda: 0.1 + rng.gauss(0, 0.01)}
        series = {n: [gen[n]() for _ in range(n1 + n2)] for n in ins}
        names = outputs(first.md)
        first.enter_init()
        assert first.call("fmi2ExitInitializationMode") == OK

        def run(f, k0, k1):
            rows = []
            for k in range(k0, k1):
                for n in ins:
                    assert f.set(n, series[n][k]) == OK
                assert f.step(k * H, H) == OK, f.messages
                rows.append(f.get(names))
            return rows

        run(first, 0, n1)
        saved = _state_bytes(first)
        straight = run(first, n1, n1 + n2)
        # the same instance, set back to the saved state
        _restore(first, saved)
        again = run(first, n1, n1 + n2)
        # a fresh instance (no parameters set, never initialised), from the serialised bytes
        _restore(second, saved)
        fresh = run(second, n1, n1 + n2)
        assert_bits_equal(f"{model} restored in the same instance", names, straight, again)
        assert_bits_equal(f"{model} restored in a fresh instance", names, straight, fresh)
        # the serialisation of a restored state is the saved one, byte for byte
        assert _state_bytes(second) == _state_bytes(first)
        assert len(saved) > 80
        with pytest.raises(Exception):
            _restore(second, saved[:40])       # a truncated state is refused (fmi2Error)
        assert second.errors()[-1].startswith("other: fmi2DeSerializeFMUstate: ")
    finally:
        first.free()
        second.free()


# ---- (d) the model description and the sources ----------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_validates_and_has_the_pythonfmu_interface(model, native):
    assert validate_fmu(str(native[model])) == []
    c = read_model_description(str(native[model]))
    p = read_model_description(str(fmu_path(model)))
    assert (c.modelName, c.description, c.fmiVersion) == (p.modelName, p.description, p.fmiVersion)
    assert c.coSimulation.modelIdentifier == p.coSimulation.modelIdentifier == model
    assert c.coSimulation.needsExecutionTool is False
    assert c.coSimulation.canGetAndSetFMUstate is True and c.coSimulation.canSerializeFMUstate is True
    assert c.coSimulation.canHandleVariableCommunicationStepSize is True

    def var(v):
        return (v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start,
                v.declaredType, v.unit, v.description)
    assert [var(v) for v in c.modelVariables] == [var(v) for v in p.modelVariables]

    def unit(u):
        b = u.baseUnit
        return (u.name, None if b is None else tuple(getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd",
                                                                             "rad", "factor", "offset")))
    assert [unit(u) for u in c.unitDefinitions] == [unit(u) for u in p.unitDefinitions]

    def unknowns(lst):
        return [(u.variable.name, [d.name for d in (u.dependencies or [])], u.dependenciesKind) for u in lst]
    assert unknowns(c.outputs) == unknowns(p.outputs)
    assert unknowns(c.initialUnknowns) == unknowns(p.initialUnknowns)
    # the source files listed are the .c files shipped, all of them
    with zipfile.ZipFile(native[model]) as zf:
        shipped = sorted(n[len("sources/"):] for n in zf.namelist() if n.startswith("sources/") and n.endswith(".c"))
        assert zf.namelist()[0] == "modelDescription.xml"
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())
    listed = c.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert sorted(listed) == shipped and f"{model}_model.c" in listed


# ---- (e) the native C host, no Python in its process ----------------------------------------------
def test_native_system_runs_in_the_c_host_without_python(native, host, tmp_path, unzip_dir):
    law = "BCITSMC" if "BCITSMC" in native else laws()[0]
    order = [law, "USMPlant", "ForceReference"]
    for model in order:
        with zipfile.ZipFile(native[model]) as zf:
            zf.extractall(tmp_path / model)
        so = (tmp_path / model / "binaries" / "linux64" / f"{model}.so").read_bytes()
        assert b"libpython" not in so and b"Py_Initialize" not in so
    args = ["--steps", str(PAPER_STEPS), "--h", "0.001",
            *fmi_host_loop_args([tmp_path / m for m in order], ["controller", "plant", "reference"])]
    proc = subprocess.run([str(host), *args], capture_output=True, text=True, env={}, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    header, body = lines[0].split(","), [[float(x) for x in ln.split(",")] for ln in lines[1:]]
    rows_host = [r[1:] for r in body]
    py = {m: fmu_path(m) for m in order}
    names, rows_py = paper_loop(law, py, unzip_dir, PAPER_STEPS)
    assert header[1:] == [n.split(".", 1)[1] for n in names]
    assert_bits_equal(f"C host (native {law} loop) vs pythonfmu in FMPy", names, rows_py, rows_host,
                      [r[0] for r in body])


PLANT_FAULTS = {   # what the Python core raises (its message is logged by both flavours)
    "u=1e308_nan_position": ({}, 1e308, H),               # ValueError: cannot convert float NaN to integer
    "u=1e200_pow_overflow": ({}, 1e200, H),               # OverflowError: (34, 'Numerical result out of range')
    "u=1e30_diverged": ({}, 1e30, H),                     # DivergenceError (position)
    "u=-1e30_diverged": ({}, -1e30, H),
    "ideal_encoder_nan": ({"x_resolution": 0.0}, 1e308, H),   # DivergenceError with x = nan
    "h=inf": ({}, 0.0, math.inf),                         # OverflowError: cannot convert float infinity to integer
    "h=nan": ({}, 0.0, math.nan),                         # communication step size nan s must be > 0
    "force_range": ({"f_range": 0.06}, 1.5, H),           # DivergenceError (contact force)
    "h_max_tiny": ({"h_max": 1e-12}, 0.0, H),             # ValueError: 10^9 inner steps: over the budget
    "h_max_subnormal": ({"h_max": 1e-310}, 0.0, H),       # ... and over float's range of counts
    "h=1e6": ({}, 0.0, 1e6),                              # ValueError: 5e9 inner steps
}


@pytest.mark.parametrize("case", list(PLANT_FAULTS))
def test_plant_failures_give_fmi2error_and_the_same_message(case, native, unzip_dir):
    params, u, h = PLANT_FAULTS[case]
    py, c = open_pair("USMPlant", native, unzip_dir)
    try:
        got = []
        for f in (py, c):
            f.set_all(params)
            f.enter_init()
            assert f.call("fmi2ExitInitializationMode") == OK
            assert f.set("u", u) == OK
            k, status = 0, OK
            while status == OK and k < 300:
                status = f.step(k * H, h)
                k += 1
            got.append((status, k))
        assert got[0][0] == FATAL and got[1] == (ERROR, got[0][1]), got
        assert c.errors() and py.errors()[:1] == c.errors(), (py.messages, c.messages)
        if not math.isnan(h):   # a refused argument leaves the instance usable; a failed step does not
            assert c.step(k * H, H) == ERROR, "a failed instance must refuse further steps"
            assert c.errors()[-1].startswith("dut: doStep after a failed step")
    finally:
        py.free()
        c.free()


def test_the_substep_budget_is_the_same_in_both_flavours(native, unzip_dir):
    """A step of exactly MAX_SUBSTEPS inner steps runs (bit for bit the same); one more is refused by
    both flavours with the same message, naming H and h_max, before anything changes."""
    from usmforce.plant.stage import MAX_SUBSTEPS
    h_max = 1e-3 / MAX_SUBSTEPS
    py, c = open_pair("USMPlant", native, unzip_dir)
    try:
        rows = []
        for f in (py, c):
            f.set_all({"h_max": h_max})
            f.enter_init()
            assert f.call("fmi2ExitInitializationMode") == OK
            assert f.set("u", 1.0) == OK
            assert f.step(0.0, 1e-3) == OK, f.messages
            rows.append(f.get(outputs(f.md)))
        assert_bits_equal("one step of MAX_SUBSTEPS inner steps", outputs(py.md), [rows[0]], [rows[1]])
        statuses = [f.step(1e-3, 1.00001e-3) for f in (py, c)]
        assert statuses == [FATAL, ERROR], statuses
        expect = (f"dut: step at t = 0.001 s: ValueError: communication step H = 0.00100001 s needs "
                  f"{MAX_SUBSTEPS + 1} inner steps of h_max = {h_max!r} s, more than the {MAX_SUBSTEPS} one step may "
                  f"take (raise h_max or shorten the step)")
        assert py.errors()[:1] == c.errors() == [expect], (py.errors(), c.errors())
    finally:
        py.free()
        c.free()


CONTROLLER_FAULTS = [   # admissible values whose product underflows to 0: ZeroDivisionError in the Python step
    ("PIDC", {"b_n": 1e-200, "K_I": 1e-200}),
    ("BCITSMC", {"b_n": 1e-200, "k_1": 1e-200}),
    ("ITSMC", {"b_n": 1e-200, "k_1": 1e-200}),
]


@pytest.mark.parametrize("law,params", CONTROLLER_FAULTS, ids=[c[0] for c in CONTROLLER_FAULTS])
def test_controller_step_failure_gives_fmi2error_and_the_same_message(law, params, native, unzip_dir):
    if law not in native:
        pytest.skip(f"no native {law}")
    py, c = open_pair(law, native, unzip_dir)
    try:
        got = []
        for f in (py, c):
            f.set_all(params)
            f.enter_init()
            assert f.call("fmi2ExitInitializationMode") == OK
            for n, v in (("x", 3.7e-4), ("f", 0.05), ("f_ref", 0.05)):
                assert f.set(n, v) == OK
            got.append(f.step(0.0, H))
        assert got == [FATAL, ERROR]
        assert c.errors() and py.errors()[:1] == c.errors(), (py.messages, c.messages)
        assert c.get(["u"]) == [0.0], "the failed step must not publish a NaN u"
    finally:
        py.free()
        c.free()


# ---- the Python-equal helpers of fmu_runtime/c/ on their own --------------------------------------
def _bits(x: float) -> str:
    return struct.pack(">d", x).hex()


def _py(fn, *args):
    """(value bits, exception type) of a Python float operation, as native_runtime_check prints it."""
    try:
        v = fn(*args)
    except Exception as exc:   # the value does not matter then
        return None, type(exc).__name__
    return _bits(v), "-"


@pytest.fixture(scope="module")
def runtime_check(tmp_path_factory) -> Path:
    from usmforce.builder.native_sources import runtime_dir
    exe = tmp_path_factory.mktemp("runtime_check") / "native_runtime_check"
    src = Path(__file__).resolve().parent / "native_runtime_check.c"
    rd = runtime_dir()
    proc = subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-I", str(rd), "-o",
                           str(exe), str(src), str(rd / "usmf_random.c"), str(rd / "usmf_pyfmt.c"), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    return exe


def _special_doubles(rng: random.Random, n: int) -> list:
    xs = [0.0, -0.0, math.inf, -math.inf, math.nan, 1.0, -1.0, 0.5, -0.5, 1.5, 2.5, -2.5, 3.5, 1e16, 1e15,
          9007199254740993.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e-5, 1e-4,
          0.1, 0.3, 2.0 ** 52 + 0.5, 123456.5, 1e-320]
    xs += [math.ldexp(1.0, e) for e in range(-1074, 1024, 7)]
    xs += [struct.unpack(">d", rng.getrandbits(64).to_bytes(8, "big"))[0] for _ in range(n)]
    xs += [rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-30, 30) for _ in range(n)]
    xs += [round(rng.uniform(-1e4, 1e4), rng.randint(0, 6)) for _ in range(n)]
    return xs


def test_runtime_helpers_equal_python(runtime_check):
    """SHA-512 and random.Random (seeds of every length up to 300 bytes, crossing SHA-512's block
    padding), repr and .6g of doubles, x ** y, round, math.exp/sin/fmod with Python's exceptions."""
    import hashlib
    rng = random.Random(2026)
    cmds, want = [], []
    for n in list(range(0, 40)) + [111, 112, 127, 128, 129, 200, 239, 240, 300]:
        data = bytes(rng.getrandbits(8) for _ in range(n))
        hx = data.hex() or "-"
        cmds.append(f"sha {hx}")
        want.append(hashlib.sha512(data).hexdigest())
        r = random.Random(data)
        vals = [r.random() for _ in range(5)] + [r.gauss(0.0, 1.0) for _ in range(5)] + [r.uniform(0.2, 1.0)
                                                                                          for _ in range(5)]
        cmds.append(f"seed {hx} 5")
        want.append(" ".join(_bits(v) for v in vals))
    for seed in ("usmforce-noise-0", "usmforce-disturbance-2147483647", "\u00e9t\u00e9 " * 40):
        r = random.Random(seed)
        cmds.append(f"seed {seed.encode().hex()} 3")
        want.append(" ".join(_bits(v) for v in [r.random() for _ in range(3)] + [r.gauss(0.0, 1.0) for _ in range(3)]
                             + [r.uniform(0.2, 1.0) for _ in range(3)]))
    xs = _special_doubles(rng, 3000)
    for x in xs:
        cmds.append(f"fmt {_bits(x)}")
        want.append(f"{x!r} {format(x, '.6g')}")
    ops = []
    ys = [2.0, 1.5, 0.5, -1.0, -2.0, 3.0, 0.0, -0.0, math.inf, -math.inf, math.nan, 1.0 / 3.0, 1e3, -1e3, 1.2e-3]
    for x in xs[:1500]:
        y = rng.choice(ys)
        if not (x < 0 and math.isfinite(y) and y != math.floor(y)):   # Python gives a complex number there
            ops.append((f"pow {_bits(x)} {_bits(y)}", _py(lambda a, b: a ** b, x, y)))
        ops.append((f"round {_bits(x)}", _py(lambda a: float(round(a)), x)))
        ops.append((f"exp {_bits(x)}", _py(math.exp, x)))
        ops.append((f"sin {_bits(x)}", _py(math.sin, x)))
        ops.append((f"fmod {_bits(x)} {_bits(y)}", _py(math.fmod, x, y)))
    proc = subprocess.run([str(runtime_check)], input="\n".join(cmds + [c for c, _ in ops]) + "\n",
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = proc.stdout.splitlines()
    assert len(got) == len(cmds) + len(ops)
    for cmd, w, g in zip(cmds, want, got):
        assert g == w, f"{cmd}: native {g!r}, Python {w!r}"
    for (cmd, (bits, exc)), g in zip(ops, got[len(cmds):]):
        gbits, gexc = g.split()
        assert gexc == exc, f"{cmd}: native raises {gexc}, Python {exc}"
        if exc == "-":
            assert gbits == bits, f"{cmd}: native {gbits}, Python {bits}"


@pytest.mark.parametrize("args,reason", [
    ((0, 0.0, math.inf, 0, 0.0), "start time inf s is not finite"),
    ((0, 0.0, math.nan, 0, 0.0), "start time nan s is not finite"),
    ((0, 0.0, 0.0, 1, -1.0), "stop time -1.0 s is not finite and >= the start time 0.0 s"),
    ((0, 0.0, 0.0, 1, math.inf), "stop time inf s is not finite and >= the start time 0.0 s"),
    ((1, math.nan, 0.0, 0, 0.0), "tolerance nan is not finite and > 0"),
], ids=["start_inf", "start_nan", "stop_before_start", "stop_inf", "tolerance_nan"])
def test_bad_setup_experiment_values_are_refused_with_the_same_message(args, reason, native, unzip_dir):
    """An infinite start time once reached the S-curve's math.fmod (a failure at initialisation);
    setupExperiment now refuses non-finite or inverted times in both flavours."""
    py, c = open_pair("ForceReference", native, unzip_dir)
    try:
        statuses = [f.call("fmi2SetupExperiment", *args) for f in (py, c)]
        assert statuses == [FATAL, ERROR]
        assert c.errors() == [f"dut: fmi2SetupExperiment: {reason}"] == py.errors()[:1]
    finally:
        py.free()
        c.free()


def test_two_instances_in_one_library_and_reset(native, unzip_dir):
    """canBeInstantiatedOnlyOncePerProcess="false": two instances of one loaded binary, stepped in
    turn, give each the rows of a run alone; fmi2Reset gives a run equal to the first."""
    rng = random.Random(21)
    u = held_random(rng, 300, -0.5, 2.0)
    alone = {}
    for seed in (1, 2):
        f = Fmu(native["USMPlant"], unzip_dir())
        try:
            alone[seed] = run_single(f, {"seed": seed}, {"u": u}, [H] * 300)[1]
            # fmi2Reset: back to the start values; the same parameters give the same run
            assert f.call("fmi2Reset") == OK
            assert run_single(f, {"seed": seed}, {"u": u}, [H] * 300)[1] == alone[seed]
        finally:
            f.free()
    f = Fmu(native["USMPlant"], unzip_dir(), "one")
    first = f.c
    f.fmu.instantiate(callbacks=f._cb, loggingOn=True)   # a second instance of the same library
    comps = {1: first, 2: f.fmu.component}
    try:
        names = outputs(f.md)
        rows = {1: [], 2: []}
        for seed, comp in comps.items():
            f.c = comp
            f.set("seed", seed)
            f.enter_init()
            rows[seed].append(f.get(names))
            assert f.call("fmi2ExitInitializationMode") == OK
            rows[seed].append(f.get(names))
        t = 0.0
        for k in range(300):
            for seed, comp in comps.items():
                f.c = comp
                assert f.set("u", u[k]) == OK
                assert f.step(t, H) == OK          # t as run_single accumulates it
                rows[seed].append(f.get(names))
            t = t + H
        for seed in comps:
            assert_bits_equal(f"instance with seed {seed} beside another", names, alone[seed], rows[seed])
        assert rows[1] != rows[2]
    finally:
        f.c = comps[2]
        f.call("fmi2FreeInstance")
        f.c = comps[1]
        f.free()


# ---- misuse sequences: the same statuses in both flavours (issue 22) -------------------------------
MISUSE = {   # calls after instantiation; the last one is the misuse, refused with the reason given
    "step_back": ([("step", 0.0), ("step", 0.001), ("step", 0.0)],
                  "doStep at t = 0.0 s: the last communication point is 0.002 s (a step starts where the last one ended)"),
    "step_jump": ([("step", 0.0), ("step", 100.0)],
                  "doStep at t = 100.0 s: the last communication point is 0.001 s (a step starts where the last one ended)"),
    "step_negative": ([("step", -5.0)],
                      "doStep at t = -5.0 s: the last communication point is 0.0 s (a step starts where the last one ended)"),
    "step_nan": ([("step", math.nan)],
                 "doStep at t = nan s: the last communication point is 0.0 s (a step starts where the last one ended)"),
    # the tolerance is of the run's time scale, not of the new step: h = 1e10 s once stretched it to 10 s (issue 33)
    "step_jump_huge_h": ([("step", 0.0), ("step", 0.001), ("step", 5.0, 1e10)],
                         "doStep at t = 5.0 s: the last communication point is 0.002 s (a step starts where the last one "
                         "ended)"),
    # a step that does not move the time (t + h == t) was accepted, and the FMU's time stood still (issue 33)
    "step_not_advancing": ([("step", 0.0), ("step", 0.001), ("step", 0.002, 1e-30)],
                           "doStep at t = 0.002 s: communication step size 1e-30 s does not advance the time (t + h == t)"),
    "start_1e308": ([("start", 1e308), ("step", 1e308)],
                    "doStep at t = 1e+308 s: communication step size 0.001 s does not advance the time (t + h == t)"),
    "step_after_terminate": ([("step", 0.0), ("call", "fmi2Terminate"), ("step", 0.001)],
                             "fmi2DoStep is not allowed in state Terminated"),
    "enter_init_twice": ([("call", "fmi2EnterInitializationMode")],
                         "fmi2EnterInitializationMode is not allowed in state Initialization Mode"),
    "exit_init_twice": ([("call", "fmi2ExitInitializationMode")],
                        "fmi2ExitInitializationMode is not allowed in state Step Mode"),
    "get_vr_ffffffff": ([("get", 0xFFFFFFFF)], "fmi2GetReal: no variable has value reference 4294967295"),
    "set_vr_ffffffff": ([("set", 0xFFFFFFFF, 1.0)], "fmi2SetReal: no variable has value reference 4294967295"),
}


@pytest.mark.parametrize("case", list(MISUSE))
def test_misuse_gives_the_same_status_and_message_in_both_flavours(case, native, unzip_dir):
    """FPI through FMPy in both flavours: every call before the misuse OK, the misuse refused
    (pythonfmu: fatal, native: error) with the same logged reason."""
    calls, reason = MISUSE[case]
    initialised = case not in ("enter_init_twice",)
    t0 = calls[0][1] if calls[0][0] == "start" else 0.0   # ("start", t0): the start time of fmi2SetupExperiment
    calls = [call for call in calls if call[0] != "start"]
    py, c = open_pair("FPI", native, unzip_dir)
    try:
        for f in (py, c):
            f.enter_init(t0)
            if initialised:
                assert f.call("fmi2ExitInitializationMode") == OK
            statuses = []
            for call in calls:
                if call[0] == "step":   # ("step", t) with h = 1 ms, or ("step", t, h)
                    statuses.append(f.step(call[1], call[2] if len(call) > 2 else 0.001))
                elif call[0] == "get":
                    statuses.append(f.call("fmi2GetReal", (fmi2ValueReference * 1)(call[1]), 1, (fmi2Real * 1)()))
                elif call[0] == "set":
                    statuses.append(f.call("fmi2SetReal", (fmi2ValueReference * 1)(call[1]), 1, (fmi2Real * 1)(call[2])))
                else:
                    statuses.append(f.call(call[1]))
            f.statuses = statuses
        assert py.statuses == [OK] * (len(calls) - 1) + [FATAL], py.messages
        assert c.statuses == [OK] * (len(calls) - 1) + [ERROR], c.messages
        assert py.errors()[:1] == c.errors() == [f"dut: {reason}"], (py.errors(), c.errors())
    finally:
        py.free()
        c.free()


EXTREME_BCITSMC = {   # case -> (parameters, inputs at the first step, the message of a refused step or None)
    "x=1e308": ({}, {"x": 1e308}, None),              # u saturates at the limit: a finite command
    "f=1e308": ({}, {"f": 1e308}, "dut: step at t = 0 s: output u = nan is not finite"),
    "m_i=5e-324": ({"m_i": 5e-324}, {}, "dut: step at t = 0 s: output u = nan is not finite"),  # c_i/m_i = inf
    "omega_d=1e308": ({"omega_d": 1e308}, {}, None),
    "b_n*k_1=0": ({"b_n": 1e-200, "k_1": 1e-200}, {},   # the one NaN that is a Python exception
                  "dut: step at t = 0 s: ZeroDivisionError: float division by zero"),
}


@pytest.mark.parametrize("case", list(EXTREME_BCITSMC))
def test_extreme_admissible_values_give_the_same_status_in_both_flavours(case, native, unzip_dir):
    """Values inside the admissible ranges that drive BCITSMC's u to NaN: the pythonfmu flavour gave u = nan
    with fmi2OK where the native one refused the step; now both refuse the same cases (pythonfmu: fatal,
    native: error) with the same message (a NaN u is a ZeroDivisionError only where the Python law raises
    one) and give the same finite u in the others."""
    params, inputs, message = EXTREME_BCITSMC[case]
    refused = message is not None
    py, c = open_pair("BCITSMC", native, unzip_dir)
    try:
        got = []
        for f in (py, c):
            f.set_all(params)
            f.enter_init()
            assert f.call("fmi2ExitInitializationMode") == OK
            f.set_all(inputs)
            got.append((f.step(0.0, 0.001), None if refused else f.get(["u"])))
        if refused:
            assert got == [(FATAL, None), (ERROR, None)], (py.errors(), c.errors())
            assert py.errors()[:1] == c.errors() == [message], (py.errors(), c.errors())
        else:
            assert got[0] == got[1] and got[0][0] == OK and math.isfinite(got[0][1][0]), got
    finally:
        py.free()
        c.free()


def test_fmu_state_calls_are_answered_as_each_model_description_declares(native, unzip_dir):
    """canGetAndSetFMUstate is false in the pythonfmu flavour and true in the native one: pythonfmu's own
    fmi2GetFMUstate answered OK (saving the variables but not the core, so a restore stepped from the wrong
    state) and its fmi2SetFMUstate set any attribute a state names (a deserialized {"core": null} would
    have replaced the core); now both are refused with the reason, and the instance steps on; the native
    flavour saves the state."""
    py, c = open_pair("FPI", native, unzip_dir)
    try:
        assert not py.md.coSimulation.canGetAndSetFMUstate and c.md.coSimulation.canGetAndSetFMUstate
        for f in (py, c):
            f.enter_init()
            assert f.call("fmi2ExitInitializationMode") == OK
        state = ctypes.c_void_p()
        assert py.call("fmi2GetFMUstate", ctypes.byref(state)) == FATAL and not state
        body = ctypes.create_string_buffer(b'{"core": null}')    # pythonfmu's state format (JSON), a crafted one
        assert py.call("fmi2DeSerializeFMUstate", body, 14, ctypes.byref(state)) == OK and state
        assert py.call("fmi2SetFMUstate", state) == FATAL            # refused: the core is not replaced
        assert py.errors()[:2] == [f"dut: fmi2{op}FMUstate is not supported by this FMU (canGetAndSetFMUstate=\"false\"; "
                                   f"the native flavour supports it)" for op in ("Get", "Set")]
        saved = ctypes.c_void_p()
        assert c.call("fmi2GetFMUstate", ctypes.byref(saved)) == OK and saved
        assert c.call("fmi2FreeFMUstate", ctypes.byref(saved)) == OK
        assert py.step(0.0, 0.001) == OK == c.step(0.0, 0.001)
    finally:
        py.free()
        c.free()


REPEATED_FAILURES = """
import ctypes, gc, json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \\
    fmi2CallbackFreeMemoryTYPE
path, case = sys.argv[1], sys.argv[2]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
real = next(v.valueReference for v in md.modelVariables if v.type == "Real")
integer = next((v.valueReference for v in md.modelVariables if v.type == "Integer"), None)
said = []
libc = ctypes.CDLL(None)
libc.calloc.restype = ctypes.c_void_p
libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: said.append((status, msg.decode())))
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="dut")
s.instantiate(callbacks=cb, loggingOn=True)
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
call = {
    "get_real_999": lambda: s.getReal([999]),
    "get_real_of_an_integer": lambda: s.getReal([integer]),
    "get_integer_of_a_real": lambda: s.getInteger([real]),
    "set_real_of_an_integer": lambda: s.setReal([integer], [1.0]),
    "set_integer_of_a_real": lambda: s.setInteger([real], [1]),
    "get_boolean": lambda: s.getBoolean([real]),
    "set_boolean": lambda: s.setBoolean([real], [True]),
    "get_string": lambda: s.getString([real]),
    "set_string": lambda: s.setString([real], ["a"]),
    "deserialize_not_json": lambda: s.deSerializeFMUstate(b"USMFSTAT not a pythonfmu state"),
}[case]
failed = 0
for _ in range(10):
    try:
        call()
    except Exception:
        failed += 1
gc.collect()
print(failed, s.getReal([0]))
s.doStep(0.0, 0.001)
gc.collect()
s.terminate()
s.freeInstance()
print("freed")
print(json.dumps(sorted({m for st, m in said if st in (3, 4)})))
"""

#: each refused call of the pythonfmu flavour -> the reason it logs (the native flavour's, where it has the call)
REFUSED_CALLS = {
    "get_real_999": "dut: fmi2GetReal: no variable has value reference 999",
    "get_real_of_an_integer": "dut: fmi2GetReal: variable adc_bits (value reference {integer}) is not a Real",
    "get_integer_of_a_real": "dut: fmi2GetInteger: variable m (value reference 0) is not an Integer",
    "set_real_of_an_integer": "dut: fmi2SetReal: variable adc_bits (value reference {integer}) is not a Real",
    "set_integer_of_a_real": "dut: fmi2SetInteger: variable m (value reference 0) is not an Integer",
    "get_boolean": "dut: fmi2GetBoolean: USMPlant has no Boolean variables",
    "set_boolean": "dut: fmi2SetBoolean: USMPlant has no Boolean variables",
    "get_string": "dut: fmi2GetString: USMPlant has no String variables",
    "set_string": "dut: fmi2SetString: USMPlant has no String variables",
    "deserialize_not_json": "fmi2DeSerializeFMUstate: the 30 bytes are not a state of this FMU (not JSON: "
                            "JSONDecodeError: Expecting value",
}


@pytest.mark.parametrize("model,case", [("USMPlant", case) for case in REFUSED_CALLS]
                         + [("FPI", "get_real_999"), ("FPI", "deserialize_not_json")])
def test_repeated_refused_calls_leave_a_pythonfmu_instance_alive(model, case, native, unzip_dir):
    """Ten refused calls of one kind on one pythonfmu instance, then good ones, a garbage collection and the
    end of the instance: no crash, each refused with its reason (issue 33, D8). Before: SIGSEGV in the 2nd-6th
    repetition of every refusal pythonfmu made itself (getInteger of a Real, getReal of an Integer,
    Boolean/String access, a non-JSON fmi2DeSerializeFMUstate), because pythonfmu 0.7's error path releases
    references it did not take; now every refusal goes through the slave's fail(), which keeps them alive
    (and getReal of value reference 999, the first fixed). In a subprocess, so that a crash fails this test
    and not the test run. The reasons are the native flavour's, where it has the call (compared below)."""
    import json
    import sys
    md = read_model_description(str(fmu_path("USMPlant")))
    integer = next(v.valueReference for v in md.modelVariables if v.type == "Integer")
    assert next(v for v in md.modelVariables if v.valueReference == integer).name == "adc_bits"
    assert next(v for v in md.modelVariables if v.valueReference == 0).name == "m"
    reason = REFUSED_CALLS[case].format(integer=integer)
    p = subprocess.run([sys.executable, "-c", REPEATED_FAILURES, str(fmu_path(model)), case], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    lines = p.stdout.split("\n")
    assert lines[0].startswith("10 [") and lines[1] == "freed", p.stdout
    said = json.loads(lines[2])
    assert any(reason in m for m in said), (reason, said)
    if case.startswith("deserialize"):
        return
    c = Fmu(native[model], unzip_dir(), "dut")   # the native flavour gives the same reason
    try:
        c.enter_init()
        assert c.call("fmi2ExitInitializationMode") == OK
        vr1 = (fmi2ValueReference * 1)(999 if case == "get_real_999" else integer if "of_an_integer" in case else 0)
        fn = {"get_real": "fmi2GetReal", "get_integer": "fmi2GetInteger", "set_real": "fmi2SetReal",
              "set_integer": "fmi2SetInteger", "get_boolean": "fmi2GetBoolean", "set_boolean": "fmi2SetBoolean",
              "get_string": "fmi2GetString", "set_string": "fmi2SetString"}["_".join(case.split("_")[:2])]
        buf = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean,
               "String": fmi2String}[fn[len("fmi2Get"):]] * 1
        assert c.call(fn, vr1, 1, buf()) == ERROR
        assert c.errors() == [reason], (c.errors(), reason)
    finally:
        c.free()


def test_native_set_real_is_all_or_nothing_and_get_real_waits_for_initialisation(native, unzip_dir):
    """fmi2SetReal({0.5, NaN}) stores nothing; fmi2GetReal in Instantiated is refused (FMI 2.0
    section 4.2.4; pythonfmu reads values there itself, so only the native flavour refuses it)."""
    c = Fmu(native["FPI"], unzip_dir(), "dut")
    try:
        vr = c.vr(["K_P", "K_I"])
        assert c.call("fmi2GetReal", vr, 2, (fmi2Real * 2)()) == ERROR
        assert c.errors() == ["dut: fmi2GetReal is not allowed in state Instantiated"]
        assert c.call("fmi2SetReal", vr, 2, (fmi2Real * 2)(0.5, math.nan)) == ERROR
        c.enter_init()
        assert c.get(["K_P", "K_I"]) == [float(c.vars["K_P"].start), float(c.vars["K_I"].start)]
    finally:
        c.free()


def test_a_non_finite_output_is_an_error_in_both_flavours(native, unzip_dir):
    """f_range = 1e308 (admissible) makes the converter step 2 f_range / 2^16 infinite and f = NaN:
    it used to come out with fmi2OK; both flavours now refuse it with the same reason."""
    py, c = open_pair("USMPlant", native, unzip_dir)
    try:
        statuses = []
        for f in (py, c):
            f.set_all({"f_range": 1e308})
            f.enter_init()
            statuses.append(f.call("fmi2ExitInitializationMode"))
        assert statuses == [FATAL, ERROR]
        assert py.errors()[:1] == c.errors() == ["dut: initialisation: output f = nan is not finite"]
    finally:
        py.free()
        c.free()
