"""The sanitizer fuzz tier: a corrupted or hostile FMU state never hurts a native FMU (issue 22).

Every native model's sources (as its FMU ships them) are compiled with
-fsanitize=address,undefined together with tests/native/state_fuzz.c, which serialises a healthy
state and deserialises and sets thousands of variants of it (every 4-byte field overwritten with
hostile int32 values, every 8-byte field with hostile doubles, header damage, truncation, random
bodies, random words, the other models' states). Required: no sanitizer report, no crash, no hang,
every call fmi2OK or fmi2Error, a refused state leaves the instance and the state it was to
overwrite unchanged, an accepted one serialises back to its bytes and can be used; and what is
certainly not a state of this model (an out-of-range mode, a random body, a damaged header, another
model's state) is refused.

Every output of the base state forged in its value array (hostile doubles and the values next to the
FMU's own) is refused (issue 33: a state with NaN outputs passed, and fmi2GetReal gave NaN with OK),
from a base in Step Mode and one in Initialization Mode after the preview; no accepted state gives a
non-finite output. Every class runs from both bases.

Besides: fmi2SetFMUstate with a state of another model of the same size (SMCC's into PIDC, both
the same bytes long) is refused with a reason and the instance goes on as before.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytestmark = pytest.mark.platform   # the sanitizer builds: not in `make check`

DRIVER = Path(__file__).resolve().parent / "state_fuzz.c"
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
ENV = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:halt_on_error=1",
       "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1", "PATH": "/usr/bin:/bin"}
TIMEOUT = 120   # seconds per model; the whole tier takes ~20 s on this 2-core machine
# the inputs of the healthy run each state comes from (value reference = table index)
INPUTS = {"USMPlant": {"u": 2.0}, "ForceReference": {}}
LAW_INPUTS = {"x": 0.0004, "f": 0.06, "f_ref": 0.1}


def fuzz_guid(model: str) -> str:
    return "{usmforce-fuzz-" + model + "}"


_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def _key(src: Path, cfile: Path) -> str:
    """The file and every local header it includes (transitively): equal keys, equal objects."""
    h = hashlib.sha256(" ".join(SANITIZE).encode())
    seen, todo = set(), [cfile]
    while todo:
        path = todo.pop()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        text = path.read_bytes()
        h.update(path.name.encode() + b"\0" + text + b"\0")
        todo += [src / name for name in _INCLUDE.findall(text.decode("utf-8", "replace"))]
    return h.hexdigest()


def _compile(cfile: Path, src: Path, objects: Path) -> Path:
    """The object of `cfile`, compiled once for all models. Two models build at a time: each compiles into
    a file of its own thread and renames it into place, so a thread never links another's half-written object
    (it did: a shared common.o still being written made the link of a law fail now and then)."""
    obj = objects / f"{_key(src, cfile)}.o"
    if not obj.exists():
        tmp = objects / f"{obj.name}.{threading.get_ident()}.tmp"
        cmd = ["gcc", "-std=c99", "-g", "-O1", "-ffp-contract=off", *SANITIZE, "-I", str(src), "-c", str(cfile),
               "-o", str(tmp)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, f"compiling {cfile.name} with the sanitizers failed:\n{proc.stderr}"
        os.replace(tmp, obj)
    return obj


def _build(spec, where: Path) -> Path:
    """The driver linked with the model's sources; the files the models share are compiled once."""
    from usmforce.builder.native import stage_sources
    src = where / spec.model / "sources"
    stage_sources(spec, src, fuzz_guid(spec.model))
    objs = [_compile(c, src, where / "objects") for c in [*sorted(src.glob("*.c")), DRIVER]]
    exe = where / spec.model / "state_fuzz"
    proc = subprocess.run(["gcc", *SANITIZE, *map(str, objs), "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, f"linking the sanitizer build of {spec.model} failed:\n{proc.stderr}"
    return exe


@pytest.fixture(scope="module")
def drivers(tmp_path_factory) -> dict:
    """model -> (spec, the sanitizer-built driver linked with that model's sources)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: the native FMUs cannot be built")
    from usmforce.builder.native_sources import specs
    where = tmp_path_factory.mktemp("state_fuzz")
    (where / "objects").mkdir()
    all_specs = specs()
    exes = [_build(all_specs[0], where)]   # the shared objects first, then two models at a time
    with ThreadPoolExecutor(2) as pool:
        exes += list(pool.map(lambda s: _build(s, where), all_specs[1:]))
    return {s.model: (s, exe) for s, exe in zip(all_specs, exes)}


def _args(spec) -> list[str]:
    from usmforce.runtime.interface import INPUT, INTEGER, OUTPUT
    inputs = INPUTS.get(spec.model, LAW_INPUTS)
    args = []
    for vr, v in enumerate(spec.variables):
        if v.causality == INPUT:
            args += ["--input", f"{vr}={inputs[v.name]!r}"]
        if v.type != INTEGER:
            args += ["--read", str(vr)]
        if v.causality == OUTPUT:
            args += ["--output", str(vr)]
    return args


def _run(exe: Path, spec, out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [str(exe), fuzz_guid(spec.model), str(out), *_args(spec), *extra]
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, env=ENV)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{spec.model}: the state fuzz did not end within {TIMEOUT} s (a hang)")


@pytest.fixture(scope="module")
def base_states(drivers, tmp_path_factory) -> dict:
    """model -> its healthy serialised state (the file the driver writes)."""
    where = tmp_path_factory.mktemp("states")
    out = {}
    for model, (spec, exe) in drivers.items():
        path = where / f"{model}.state"
        proc = _run(exe, spec, path, "--dump-only")
        assert proc.returncode == 0, f"{model}: the healthy run failed:\n{proc.stdout}\n{proc.stderr}"
        out[model] = path
    return out


def _tallies(stdout: str) -> dict:
    return {m[1]: (int(m[2]), int(m[3]), int(m[4]))
            for m in re.finditer(r"^(\w+) variants (\d+) refused (\d+) accepted (\d+)$", stdout, re.M)}


@pytest.mark.parametrize("base", ["step", "init"])
@pytest.mark.parametrize("model", ["USMPlant", "ForceReference", "BCITSMC", "FPI", "ITSMC", "PIDC", "SMCC"])
def test_hostile_states_are_refused_or_harmless(model, base, drivers, base_states, tmp_path):
    spec, exe = drivers[model]
    foreign = [a for m, p in base_states.items() if m != model for a in ("--foreign", str(p))]
    proc = _run(exe, spec, tmp_path / "base.state", *foreign, *(["--init"] if base == "init" else []))
    report = "\n".join(proc.stderr.splitlines()[:40])
    assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, f"{model}:\n{report}"
    violations = [line for line in proc.stdout.splitlines() if line.startswith("VIOLATION")]
    assert not violations, f"{model}: {len(violations)} broken promises, the first:\n" + "\n".join(violations[:10])
    assert proc.returncode == 0, f"{model}: exit status {proc.returncode}\n{report}"
    t = _tallies(proc.stdout)
    # certainly not a state of this model: every one refused
    for cls in ("mode", "header", "random_bodies", "foreign_as_is"):
        n, refused, _ = t[cls]
        assert n > 0 and refused == n, f"{model}: {cls}: {n - refused} of {n} accepted"
    assert t["foreign_as_is"][0] == len(base_states) - 1
    # single fields: the hostile values of the fields that matter are refused, the others (a value
    # a run could reach) may be accepted; both happen
    n, refused, accepted = t["fields"]
    assert n > 500 and refused > 0 and accepted > 0, (model, t["fields"])
    # a forged output: refused (the driver also reports an accepted one as a violation)
    from usmforce.runtime.interface import OUTPUT
    n, refused, _ = t["outputs"]
    assert n >= 10 * sum(v.causality == OUTPUT for v in spec.variables) and refused == n, (model, t["outputs"])


def test_set_state_of_another_model_is_refused(tmp_path):
    """PIDC and SMCC instances have blocks of the same size: SMCC's state must not go into PIDC."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: the native FMUs cannot be built")
    from usmforce.builder.native import build
    from test_native_fmus import ERROR, OK, Fmu

    built = {p.stem: p for p in build(dest=tmp_path / "fmus", only=["PIDC", "SMCC"])}
    fmus = {}
    for model, path in built.items():
        f = Fmu(path, tmp_path / model, model)
        f.enter_init()
        assert f.call("fmi2ExitInitializationMode") == OK
        for k in range(5):
            f.set_all({"x": 0.0004, "f": 0.06, "f_ref": 0.1})
            assert f.step(k * 1e-3, 1e-3) == OK
        fmus[model] = f
    pidc, smcc = fmus["PIDC"], fmus["SMCC"]
    smcc_state, own = ctypes.c_void_p(), ctypes.c_void_p()
    assert smcc.call("fmi2GetFMUstate", ctypes.byref(smcc_state)) == OK
    assert pidc.call("fmi2GetFMUstate", ctypes.byref(own)) == OK
    sizes = []
    for f, st in ((pidc, own), (smcc, smcc_state)):
        n = ctypes.c_size_t()
        assert f.call("fmi2SerializedFMUstateSize", st, ctypes.byref(n)) == OK
        sizes.append(n.value)
    assert sizes[0] == sizes[1], sizes   # the case a size check alone lets through

    def next_u():
        pidc.set_all({"x": 0.0004, "f": 0.06, "f_ref": 0.1})
        assert pidc.step(5e-3, 1e-3) == OK, pidc.messages
        return pidc.get(["u"])[0]

    assert pidc.call("fmi2SetFMUstate", smcc_state) == ERROR
    assert any("fmi2SetFMUstate: the state is one of SMCC" in m for m in pidc.errors()), pidc.errors()
    u_after_refusal = next_u()
    assert pidc.call("fmi2SetFMUstate", own) == OK
    assert next_u() == u_after_refusal   # the refused call changed nothing
    for f, st in ((pidc, own), (smcc, smcc_state)):
        assert f.call("fmi2FreeFMUstate", ctypes.byref(st)) == OK
        f.free()
