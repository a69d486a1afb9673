"""The C99 cores of the controller laws (controller_fmu/c/) against the Python cores, bit for bit.

The laws are the registry's: every law of usmforce.controllers.LAWS whose C core is in controller_fmu/c/
(usmforce.builder.native_sources.specs, the laws the native build makes FMUs of); a registered law without
a C core is skipped with a reason naming it (the build makes only its pythonfmu FMU: a Python-only law is
allowed, native.missing_cores reports it, so it is reported here too rather than failed). A new law, e.g.
from `usmforce new-controller`, is compared without editing this file (tests/native/test_new_law.py
checks that for the template's law).

The laws and the shared parts are compiled into one shared library (one gcc call per file,
-std=c99 -O2 -fPIC -ffp-contract=off -Wall -Wextra -Werror -pedantic, the <L>_params.h headers
generated from the Python variable tables by usmforce.builder.native_sources.params_header, the <L>_check
functions from the Python validators by native_sources.law_check, as the FMUs' <L>_model.c, and a probe
laws_probe.c generated here from the registry with the macros of tests/native/laws_probe.h, for the struct
sizes and the internal signals) and called through ctypes. The internal signals of a law are the fields of
its <L>_State (state_signals: its usm_Base's and usm_Sliding's pieces, each double or int field by name),
each compared with the Python law's attribute of the same name (a field without one fails, naming it):
(a) random excitation: every u and every internal signal compared
    bit for bit at every step, for the defaults, the design values, a changed set, all zero-able
    gains at 0 and 25 random parameter sets per law, with constant and varying h;
(b) the closed loop with the Python plant core (default parameters) and the paper's 0.5 Hz S-curve,
    C and Python laws in lockstep for 2 s;
(c) every ParameterError of validate()'s cross checks (check_common, check_adaptive_bounds; the table
    ranges are the FMI layer's checks, tests/native/test_native_fmus.py): the C text equals the Python
    text byte for byte; the return code of the Python exception of a step (invalid h: no state
    changed; ZeroDivisionError);
(d) the state struct is plain old data: a copy taken mid-run continues with the same u.

Where this holds: bit-equality of the C and the Python code holds on one machine, where both call the same
libm in processes on the same glibc code path (linux64 here; with FMA or without, not across the two, nor
across platforms: docs/native.md "Across platforms").
"""
from __future__ import annotations

import ctypes
import importlib
import math
import re
import shutil
import struct
import subprocess
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from usmforce.builder.native_sources import specs
from usmforce.controllers import LAWS
from usmforce.plant.reference import ForceReference
from usmforce.plant.stage import USMStage
from usmforce.runtime.interface import INTEGER, PARAMETER, ParameterError, check_values, defaults

from conftest import ROOT

RUNTIME_DIR = ROOT / "fmu_runtime" / "c"   # usmf_ns.h, and usmf_id.h: the prefix "usmforce_" of common.c's names
HERE = Path(__file__).resolve().parent
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic"]
MSG_LEN = 512
USM_OK, USM_BAD_STEP, USM_ZERO_DIVISION = 0, 1, 2   # how a C law's step ends (common.h)


@dataclass(frozen=True)
class Core:
    """A law with a C core: its Python module and the folder of its <name>.[ch] (and of common.[ch])."""
    name: str
    module: object
    c_dir: Path

    @property
    def law(self):
        return getattr(self.module, self.name)


def registered_cores() -> dict:
    """name -> Core of every law of LAWS with a C core, as the native build takes them (specs())."""
    return {s.model: Core(s.model, importlib.import_module(LAWS[s.model].__module__), s.core_dir)
            for s in specs() if s.model in LAWS}


#: the laws compared here (tests/native/test_new_law.py adds the template's law for its own library)
CORES = registered_cores()
#: the registered laws without a C core: reported as skipped
NO_CORE = tuple(name for name in LAWS if name not in CORES)


def law_params():
    """pytest parameters: every registered law, skipped (with the reason) if it has no C core."""
    return [pytest.param(name, marks=pytest.mark.skip(
        reason=f"{name}: registered in usmforce.controllers.LAWS but it has no C core (controller_fmu/c/"
               f"{name.lower()}.c and .h; `python -m usmforce.builder.native --list`): its native FMU is not built, "
               "so there is no C law to compare")) if name in NO_CORE else name for name in LAWS]


def seed(name: str) -> int:
    """A law's own offset of the random seeds (the same in every run, whichever laws are registered)."""
    return zlib.crc32(name.encode()) % 1000


def module(name: str):
    return CORES[name].module


def law_class(name: str):
    return CORES[name].law


def params_header(name: str) -> str:
    from usmforce.builder.native_sources import params_header as generate
    return generate(name, module(name).VARIABLES)


# ---- the internal signals: the fields of the C state, by the Python attributes' names -------------
# the usm_Base pieces compared (the Python LawBase's attributes: common.py), and usm_Sliding's (SlidingLaw)
_BASE = (("u", "s->{m}.u"), ("u_unsat", "s->{m}.u_unsat"), ("saturated", "(double)s->{m}.saturated"),
         ("diff.x_hat", "s->{m}.diff.x_hat"), ("diff.v_hat", "s->{m}.diff.v_hat"), ("diff.a_hat", "s->{m}.diff.a_hat"),
         ("imp.e_l", "s->{m}.imp.e_l"))
_SLIDING = (("z0", "s->{m}.z0"), ("I_s", "s->{m}.I_s"))
_MEMBERS = {"usm_Base": _BASE, "usm_Sliding": _SLIDING}


def state_fields(header: Path, name: str) -> list:
    """(type, field) of every member of `typedef struct { ... } <name>_State;` in the law's header, in order."""
    text = re.sub(r"/\*.*?\*/", " ", header.read_text(), flags=re.S)
    mo = re.search(r"typedef\s+struct\s*\{(.*?)\}\s*" + re.escape(name) + r"_State\s*;", text, flags=re.S)
    if mo is None:
        pytest.fail(f"{header}: no `typedef struct {{ ... }} {name}_State;`")
    out = []
    for decl in (d.strip() for d in mo.group(1).split(";")):
        if not decl:
            continue
        mt = re.fullmatch(r"(\w+)\s+(.*)", decl, flags=re.S)
        if mt is None:
            pytest.fail(f"{header}: {name}_State member {decl!r} not understood")
        out += [(mt.group(1), f.strip()) for f in mt.group(2).split(",")]
    return out


def state_signals(name: str) -> list:
    """(Python attribute, C expression) of the law's internal signals: every member of its C state, by name.
    A usm_Base or usm_Sliding member gives its pieces; a double or int the field of the same name; any other
    member (an array, another struct) fails, naming it, as does a field the Python law has no attribute of
    (after a step)."""
    core = CORES[name]
    out = []
    py_law = core.law({})
    py_law.step(1e-3, 1e-6, 0.05, 0.1)   # the signals of a step are attributes once it is taken
    for typ, field in state_fields(core.c_dir / f"{name.lower()}.h", name):
        if typ in _MEMBERS:
            out += [(attr, expr.format(m=field)) for attr, expr in _MEMBERS[typ]]
        elif typ in ("double", "int") and re.fullmatch(r"\w+", field):
            out.append((field, f"s->{field}" if typ == "double" else f"(double)s->{field}"))
        else:
            pytest.fail(f"{name}: the state member {typ} {field} is not compared (a double, an int, usm_Base or "
                        f"usm_Sliding is): extend state_signals in {Path(__file__).name}")
    for attr, _ in out:
        obj = py_law
        for part in attr.split("."):
            if not hasattr(obj, part):
                pytest.fail(f"{name}: the C state field {attr} has no Python attribute of that name in "
                            f"{core.module.__name__}.{name}: name the C state's fields as the Python law's attributes")
            obj = getattr(obj, part)
    if not out:
        pytest.fail(f"{name}: its C state has no field to compare")
    return out


_SIGNALS: dict = {}


def signal_names(name: str) -> tuple:
    if name not in _SIGNALS:
        _SIGNALS[name] = state_signals(name)
    return tuple(attr for attr, _ in _SIGNALS[name])


def probe_source(names) -> str:
    """laws_probe.c: SIZES and SIGNALS (tests/native/laws_probe.h) of every law of `names`."""
    lines = ["/* generated by tests/native/test_native_laws.py from the registry: do not edit */",
             '#include "laws_probe.h"', ""]
    lines += [f'#include "{name.lower()}.h"' for name in names] + [""]
    for name in names:
        signal_names(name)
        lines += [f"SIZES({name})", f"SIGNALS({name}, {', '.join(expr for _, expr in _SIGNALS[name])})", ""]
    return "\n".join(lines)


def py_signals(law, name: str) -> list:
    out = []
    for attr in signal_names(name):
        obj = law
        for part in attr.split("."):
            obj = getattr(obj, part)
        out.append(float(obj))
    return out


def bits(u: float) -> bytes:
    return struct.pack("<d", u)


def check_source(name: str) -> str:
    """<name>_check, generated from the law's Python validator as in the FMU's <name>_model.c."""
    from usmforce.builder.native_sources import law_check
    return f'#include "{name.lower()}.h"\n\n' + law_check(name, module(name).validate) + "\n"


def build_lib(d: Path, names) -> ctypes.CDLL:
    """The shared library of the laws `names` (CORES), with their generated headers, checks and probe, in `d`."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found on PATH: the C laws (controller_fmu/c/) cannot be compiled")
    names = list(names)
    c_dirs = list(dict.fromkeys(CORES[name].c_dir for name in names))
    for name in names:
        (d / f"{name}_params.h").write_text(params_header(name))
        (d / f"{name}_check.c").write_text(check_source(name))
    (d / "laws_probe.c").write_text(probe_source(names))
    sources = [c_dirs[0] / "common.c"] + [CORES[name].c_dir / f"{name.lower()}.c" for name in names]
    sources += [d / f"{name}_check.c" for name in names]
    sources += [RUNTIME_DIR / "usmf_pyfmt.c", d / "laws_probe.c"]
    includes = [arg for where in [d, *c_dirs, RUNTIME_DIR, HERE] for arg in ("-I", str(where))]
    objects = []
    for src in sources:  # one compile job at a time
        obj = d / (src.stem + ".o")
        proc = subprocess.run([gcc, *CFLAGS, *includes, "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert proc.returncode == 0, f"gcc {src.name}:\n{proc.stderr}"
        objects.append(str(obj))
    so = d / "liblaws.so"
    proc = subprocess.run([gcc, "-shared", "-o", str(so), *objects, "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lib = ctypes.CDLL(str(so))
    for name in names:
        for fn in ("state_size", "params_size"):
            getattr(lib, f"laws_{fn}_{name}").restype = ctypes.c_size_t
        getattr(lib, f"{name}_check").argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
        getattr(lib, f"{name}_check").restype = ctypes.c_int
        getattr(lib, f"{name}_init").argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        getattr(lib, f"{name}_init").restype = None
        getattr(lib, f"{name}_step").argtypes = ([ctypes.c_void_p, ctypes.c_void_p] + [ctypes.c_double] * 4
                                                 + [ctypes.POINTER(ctypes.c_double)])
        getattr(lib, f"{name}_step").restype = ctypes.c_int
        getattr(lib, f"laws_signals_{name}").argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        getattr(lib, f"laws_signals_{name}").restype = ctypes.c_size_t
    return lib


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build_lib(tmp_path_factory.mktemp("native_laws"), CORES)


def params_struct(name: str):
    """The ctypes twin of <name>_Params: one field per PARAMETER of the table, in table order."""
    fields = [(v.name, ctypes.c_int if v.type == INTEGER else ctypes.c_double)
              for v in module(name).VARIABLES if v.causality == PARAMETER]
    return type(f"{name}_Params", (ctypes.Structure,), {"_fields_": fields})


class CLaw:
    """One C law instance: Params struct from the table defaults updated by `changes`, its state."""

    def __init__(self, lib, name: str, changes: dict | None = None, check: bool = True):
        self.lib, self.name = lib, name
        values = defaults(module(name).VARIABLES)
        values.update(changes or {})
        P = params_struct(name)
        assert ctypes.sizeof(P) == getattr(lib, f"laws_params_size_{name}")(), f"{name}_Params layout"
        self.params = P(**values)
        self.size = getattr(lib, f"laws_state_size_{name}")()
        self.state = ctypes.create_string_buffer(self.size)
        self._step = getattr(lib, f"{name}_step")
        if check:
            msg = self.check()
            assert msg is None, f"{name}: C check refused valid parameters: {msg}"
        getattr(lib, f"{name}_init")(self.state, ctypes.byref(self.params))

    def check(self):
        buf = ctypes.create_string_buffer(MSG_LEN)
        rc = getattr(self.lib, f"{self.name}_check")(ctypes.byref(self.params), buf, MSG_LEN)
        return buf.value.decode() if rc else None

    def step(self, h, x, f, f_ref) -> float:
        """u of a step that ends with USM_OK (common.h)."""
        rc, u = self.step_rc(h, x, f, f_ref)
        assert rc == USM_OK, f"{self.name}: step returned {rc}"
        return u

    def step_rc(self, h, x, f, f_ref) -> tuple:
        """(return code, u) of a step."""
        u = ctypes.c_double()
        rc = self._step(self.state, ctypes.byref(self.params), h, x, f, f_ref, ctypes.byref(u))
        return rc, u.value

    def signals(self) -> list:
        """The internal signals of the state (the Python attributes signal_names(name))."""
        out = (ctypes.c_double * 64)()
        n = getattr(self.lib, f"laws_signals_{self.name}")(self.state, out)
        assert n == len(signal_names(self.name))
        return list(out[:n])

    def copy(self) -> "CLaw":
        other = object.__new__(CLaw)
        other.__dict__.update(self.__dict__)
        other.state = ctypes.create_string_buffer(self.size)
        ctypes.memmove(other.state, self.state, self.size)  # FMU state save = memcpy
        return other


def py_message(name: str, changes: dict):
    values = defaults(module(name).VARIABLES)
    values.update(changes)
    try:
        law_class(name)(values)
    except ParameterError as exc:
        return str(exc)
    return None


# ---- excitation ---------------------------------------------------------------------------------
def excitation(seed: int, n: int, vary_h: bool):
    """Random (h, x, f, f_ref) sequences: a stepping reference, a wandering encoder position
    (quantised to 20 nm, with jumps) and a noisy force that follows the reference with a lag, in
    stretches of 250 steps whose intensity is drawn from three decades, so that saturated and
    unsaturated stretches alternate."""
    rng = np.random.default_rng(seed)
    scale = rng.choice([0.03, 0.3, 3.0], n // 250 + 1)[np.arange(n) // 250]
    jumps = np.where(rng.random(n) < 0.005, rng.normal(0.0, 2e-6, n), 0.0)
    x = 1e-5 + np.cumsum(scale * (rng.normal(0.0, 2e-9, n) + jumps))
    x = np.round(x / 2e-8) * 2e-8
    f_ref = 0.05 + 0.1 * (rng.random(n // 200 + 1) < 0.5)[np.arange(n) // 200]
    lag = np.empty(n)  # the force follows the reference with a 20 ms lag, plus noise
    y = f_ref[0]
    for k in range(n):
        y += 0.05 * (f_ref[k] - y)
        lag[k] = y
    f = lag + scale * rng.normal(0.0, 3e-4, n)
    exact = rng.random(n) < 0.02  # exact zero force errors (sign(0), ties of the anti-windup tests)
    f[exact] = f_ref[exact]
    h = np.full(n, 1e-3)
    if vary_h:  # repeated values (the cached transition matrix) and arbitrary ones
        h = np.where(rng.random(n) < 0.5, rng.choice([1e-3, 5e-4, 2e-3], n), rng.uniform(2e-4, 3e-3, n))
    return h.tolist(), x.tolist(), f.tolist(), f_ref.tolist()


def variants(name: str):
    """Parameter sets: the defaults, the design values (DESIGN_PARAMETERS, if the law keeps them beside
    tuned ones), a changed set (law-specific for the five of the paper suite; for any other law every
    non-zero start value times 1.5 and u_max a tenth, so that the excitation saturates it, if its
    validator admits that), and every gain with the admissible range [0, ...) at 0."""
    mod = module(name)
    design = {v.name: v.start for v in getattr(mod, "DESIGN_PARAMETERS", mod.PARAMETERS)}
    changed = {
        "BCITSMC": {"k_i": 3947.61, "x_d": 1e-4, "rho": 0.3, "K_s_min": 0.2, "K_s0": 1.0, "omega_d": 1000.0},
        "ITSMC": {"k_i": 3947.61, "x_d": -2e-5, "Lambda": 0.0, "gamma": 0.0, "u_max": 2.0},
        "SMCC": {"k_i": 0.0, "alpha": 30.0, "d": 0.05, "c_i": 300.0, "m_i": 2.0},
        "PIDC": {"K_I": 0.0, "k_i": 0.0, "u_max": 3.0, "K_D": 50.0},
        "FPI": {"K_P": 300.0, "u_max": 1.0},
    }.get(name)
    if changed is None:
        changed = {v.name: v.start * (0.1 if v.name == "u_max" else 1.5) for v in mod.PARAMETERS
                   if v.type != INTEGER and v.start != 0.0}
        if py_cross_check_message(name, changed) is not None:
            changed = {}
    keep = {"PIDC": ("K_P", "K_D"), "FPI": ("K_P",)}.get(name, ())
    zeros = {v.name: 0.0 for v in mod.PARAMETERS  # the gains that may be 0 switched off
             if v.lo == 0.0 and not v.lo_open and v.name not in keep}
    return {"default": {}, "design": design, "changed": changed, "zeros": zeros}


def assert_same(name: str, label: str, k: int, u_c: float, u_py: float, c_law, py_law) -> None:
    """u and every internal signal bit for bit; a mismatch names the law, the step and both values."""
    if bits(u_c) != bits(u_py):
        pytest.fail(f"{name} ({label}): step {k}: C u = {u_c!r}, Python u = {u_py!r}")
    for sig, a, b in zip(signal_names(name), c_law.signals(), py_signals(py_law, name)):
        if bits(a) != bits(b):
            pytest.fail(f"{name} ({label}): step {k}: internal {sig}: C {a!r}, Python {b!r}")


def compare_run(lib, name: str, changes: dict, seq, label: str):
    c_law = CLaw(lib, name, changes)
    values = defaults(module(name).VARIABLES)
    values.update(changes)
    py_law = law_class(name)(values)
    saturated = 0
    for k, (h, x, f, r) in enumerate(zip(*seq)):
        u_py = py_law.step(h, x, f, r)
        u_c = c_law.step(h, x, f, r)
        assert_same(name, label, k, u_c, u_py, c_law, py_law)
        saturated += abs(u_py) >= values["u_max"]
    return saturated


@pytest.mark.parametrize("name", law_params())
def test_random_excitation(lib, name):
    """(a) thousands of random steps per parameter set, every u bit for bit (h varies in one run)."""
    n = 3000
    total_sat = total = 0
    for i, (label, changes) in enumerate(variants(name).items()):
        seq = excitation(1000 + 17 * i + seed(name), n, vary_h=(label == "changed"))
        total_sat += compare_run(lib, name, changes, seq, label)
        total += n
    # the excitation reaches both regimes (the anti-windup branches are exercised)
    assert 0 < total_sat < total, f"{name}: {total_sat} of {total} steps saturated"


def random_params(name: str, rng) -> dict:
    """A random admissible-looking parameter set: every start value scaled by up to 2x either way,
    bounds [0, ...) hit exactly now and then (gains switched off), the adaptive bounds ordered."""
    out = {}
    for v in module(name).PARAMETERS:
        if v.lo == 0.0 and not v.lo_open and rng.random() < 0.15:
            out[v.name] = 0.0
        elif v.name == "rho":
            out[v.name] = float(rng.uniform(0.1, 0.95))
        elif v.name == "x_d":
            out[v.name] = float(rng.normal(0.0, 2e-5))
        elif v.start == 0.0:
            out[v.name] = float(rng.choice([0.0, 3947.61 if v.name == "k_i" else 1.0]) * np.exp(rng.uniform(-1, 1)))
        else:
            out[v.name] = float(v.start * np.exp(rng.uniform(-0.7, 0.7)))
    if "K_s0" in out:
        out["K_s_min"], out["K_s0"], out["K_s_max"] = sorted((out["K_s_min"], out["K_s0"], out["K_s_max"]))
    return out


@pytest.mark.parametrize("name", law_params())
def test_random_parameters(lib, name):
    """(a) 25 random parameter sets of 240 steps each (varying h): every u and internal signal
    bit for bit; expressions of the parameters alone are computed once per set, so many sets."""
    rng = np.random.default_rng(20261215 + seed(name))
    for i in range(25):
        changes = random_params(name, rng)
        msg = py_message(name, changes)
        if msg is not None:  # not admissible: both flavours say the same
            assert CLaw(lib, name, changes, check=False).check() == msg
            continue
        compare_run(lib, name, changes, excitation(int(rng.integers(1 << 30)), 240, vary_h=True), f"set {i} {changes}")


@pytest.mark.parametrize("name", law_params())
def test_closed_loop_scurve(lib, name):
    """(b) the Python plant core with the 0.5 Hz S-curve, one plant per law flavour, 2 s in lockstep."""
    h = 1e-3
    ref = ForceReference({})
    plant_c, plant_py = USMStage({}), USMStage({})
    c_law, py_law = CLaw(lib, name), law_class(name)({})
    for k in range(2000):
        t = k * h
        r = ref.value(t)
        u_c = c_law.step(h, plant_c.x_meas, plant_c.f_meas, r)
        u_py = py_law.step(h, plant_py.x_meas, plant_py.f_meas, r)
        assert_same(name, f"closed loop, t = {t:.3f} s", k, u_c, u_py, c_law, py_law)
        plant_c.step(t, h, u_c)
        plant_py.step(t, h, u_py)
    assert (plant_c.x_meas, plant_c.f_meas) == (plant_py.x_meas, plant_py.f_meas)
    assert abs(plant_py.f_true - ref.value(2.0)) < 0.05  # the loop tracks (not a diverged run)


# ---- parameter messages -------------------------------------------------------------------------
def probes(var):
    """Values around every bound of a table row, the non-finite ones and a few plain ones."""
    out = [math.nan, math.inf, -math.inf, -1e300, 1e300, -1.0, -0.0, 0.0, 5e-324, 1e-05, 0.1, 1.0,
           123456.789, 1e16, 2.5e-7]
    for bound in (var.lo, var.hi):
        if bound is not None:
            out += [bound, math.nextafter(bound, -math.inf), math.nextafter(bound, math.inf),
                    bound - 1.0, bound + 1.0]
    return out


CROSS = {
    # check_common: c_i/m_i underflows to 0 with both in range
    "common": [{"c_i": 5e-324, "m_i": 2.0}, {"c_i": 1e-300, "m_i": 1e10}],
    # check_adaptive_bounds
    "adaptive": [{"K_s_min": 2.0, "K_s_max": 1.0}, {"K_s_min": 0.5, "K_s_max": 0.5, "K_s0": 0.25},
                 {"K_s0": 1e6}, {"K_s_min": 0.1, "K_s0": 0.01}, {"K_s_min": 1e-05, "K_s_max": 1e-05, "K_s0": 1e-05},
                 {"K_s_min": 0.3, "K_s_max": 0.1, "K_s0": 0.2}],
}


def py_cross_check_message(name: str, changes: dict):
    """validate()'s message for parameters the table admits (None if it accepts them); "table" if the table
    ranges refuse them (the FMI layer's check, not the C law's)."""
    values = defaults(module(name).VARIABLES)
    values.update(changes)
    try:
        check_values(module(name).PARAMETERS, values)
    except ParameterError:
        return "table"
    return py_message(name, changes)


@pytest.mark.parametrize("name", law_params())
def test_parameter_messages(lib, name):
    """(c) every ParameterError of validate()'s cross checks: the C message equals the Python message,
    byte for byte; parameters the table admits and the cross checks too are accepted by both."""
    kinds = set()
    table = [v for v in module(name).VARIABLES if v.causality == PARAMETER]
    cases = [{v.name: value} for v in table for value in probes(v)]
    names = {v.name for v in table}
    for group in CROSS.values():
        cases += [c for c in group if set(c) <= names]
    admitted = 0
    for changes in cases:
        expected = py_cross_check_message(name, changes)
        if expected == "table":
            continue
        admitted += 1
        got = CLaw(lib, name, changes, check=False).check()
        assert got == expected, f"{name} {changes}: C {got!r} != Python {expected!r}"
        if expected:
            kinds.add(next((k for k in ("c_i/m_i", "must not exceed", "must lie in") if k in expected), expected))
    want = set()
    if "c_i" in names:
        want.add("c_i/m_i")
    if "K_s0" in names:
        want |= {"must not exceed", "must lie in"}
    assert kinds == want, f"{name}: message kinds reached {sorted(kinds)}"
    assert admitted > len(table), f"{name}: only {admitted} cases pass the table ranges"


def test_refused_step_leaves_the_state_unchanged(lib):
    """A step size that is not positive and finite: Python's check_step raises ValueError, the C step
    returns USM_BAD_STEP (its message is the FMI glue's, tests/native/test_native_fmus.py) without
    touching the state."""
    for name in CORES:
        law = CLaw(lib, name)
        law.step(1e-3, 1e-6, 0.05, 0.1)
        before = law.state.raw
        for h in (0.0, -0.0, -1e-3, math.inf, -math.inf, math.nan):
            with pytest.raises(ValueError):
                law_class(name)({}).step(h, 1e-6, 0.05, 0.1)
            rc, u = law.step_rc(h, 1e-6, 0.05, 0.1)
            assert rc == USM_BAD_STEP and math.isnan(u), (name, h, rc, u)
            assert law.state.raw == before, f"{name}: state changed by a refused step h = {h!r}"


@pytest.mark.parametrize("name, changes", [("BCITSMC", {"b_n": 1e-200, "k_1": 1e-200}),
                                           ("ITSMC", {"b_n": 1e-200, "k_1": 1e-200}),
                                           ("PIDC", {"b_n": 1e-200, "K_I": 1e-200})])
def test_zero_division(lib, name, changes):
    """Admissible parameters whose product underflows: Python's step raises ZeroDivisionError, the C step
    returns USM_ZERO_DIVISION."""
    assert py_message(name, changes) is None
    with pytest.raises(ZeroDivisionError):
        law_class(name)({**defaults(module(name).VARIABLES), **changes}).step(1e-3, 1e-6, 0.05, 0.1)
    rc, u = CLaw(lib, name, changes).step_rc(1e-3, 1e-6, 0.05, 0.1)
    assert rc == USM_ZERO_DIVISION and math.isnan(u), (rc, u)


@pytest.mark.parametrize("name, inputs", [("BCITSMC", (1e-6, 1e308, 0.1)), ("ITSMC", (1e-6, 1e308, -1e308))])
def test_nan_u_of_extreme_values_is_not_a_zero_division(lib, name, inputs):
    """Inputs near the double range drive u to NaN in both flavours: Python returns it (the slave then
    refuses the output), the C step returns it with USM_OK, not as the ZeroDivisionError of a step."""
    u_py = law_class(name)({}).step(1e-3, *inputs)
    rc, u = CLaw(lib, name).step_rc(1e-3, *inputs)
    assert math.isnan(u_py) and rc == USM_OK and math.isnan(u), (u_py, rc, u)


# ---- the state is plain old data ----------------------------------------------------------------
@pytest.mark.parametrize("name", law_params())
def test_state_copy(lib, name):
    """(d) a state copied by memcpy mid-run continues bit for bit; the Python law agrees throughout."""
    seq = list(zip(*excitation(55 + seed(name), 1200, vary_h=True)))
    law, py_law = CLaw(lib, name), law_class(name)({})
    fresh = CLaw(lib, name)
    assert fresh.state.raw == law.state.raw  # init is deterministic to the byte (padding included)
    for h, x, f, r in seq[:600]:
        assert bits(law.step(h, x, f, r)) == bits(py_law.step(h, x, f, r))
    saved = law.copy()
    assert saved.state.raw == law.state.raw
    out = [law.step(*s) for s in seq[600:]]
    out_copy = [saved.step(*s) for s in seq[600:]]
    out_py = [py_law.step(*s) for s in seq[600:]]
    for k, (a, b, c) in enumerate(zip(out, out_copy, out_py)):
        assert bits(a) == bits(b) == bits(c), f"{name}: step {600 + k}: run {a!r}, copy {b!r}, Python {c!r}"
    assert saved.state.raw == law.state.raw


# ---- the laws compared are the registry's ----------------------------------------------------------
def test_every_registered_law_is_compared_and_every_c_law_is_registered():
    """The laws compared here are the registered laws with a C core, as the native build takes them
    (native_models); the others are skipped above with their name. A C core in controller_fmu/c/ that no
    registered law owns (a renamed or removed Python law) would be built by nobody and compared by nobody:
    it fails here, naming its file."""
    from usmforce.builder.native import missing_cores, native_models
    assert set(CORES) == set(native_models()) & set(LAWS)
    assert set(NO_CORE) == set(missing_cores())
    assert [p if isinstance(p, str) else p.values[0] for p in law_params()] == list(LAWS)
    c_dir = registered_cores()[next(iter(CORES))].c_dir if CORES else ROOT / "controller_fmu" / "c"
    owners = {name.lower() for name in LAWS} | {"common"}
    orphans = sorted(p.name for p in c_dir.glob("*.[ch]") if p.stem not in owners)
    assert not orphans, f"C files in {c_dir} of no registered law (usmforce.controllers.LAWS): {orphans}"
