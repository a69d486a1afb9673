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

Field by field (issue 34): the layout of each model's serialised state is found by the compiler (a probe
including the model's <MODEL>_model.c prints the offset and size of every field: the FMI layer's head, the
values, the core's parameters and state, nested structs expanded), and each field that must be checked
(`required`) must have at least one of its hostile values refused, the field named if not: every field of
the plant's and the reference's state (less FREE_FIELDS, each with its reason), the head, the values and
the parameters of every model, from a base in Step Mode (from one in Initialization Mode the head and the
values: the core is rebuilt at its exit). A new state field that no <Model>_check_state validates fails.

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


# ---- the fields of a state: where each one is in the serialised state --------------------------------
SER_HEADER = 80   # usmf_core.c: the magic, the size, the GUID; then the block: usmf_Head, the values, the core
_TYPEDEF = re.compile(r"typedef\s+struct\s*\{([^{}]*)\}\s*(\w+)\s*;")


def _align16(n: int) -> int:
    return (n + 15) & ~15


def _structs(src: Path) -> dict:
    """name -> [(type, declarator)] of every `typedef struct { ... } name;` of the model's sources."""
    out = {}
    for path in sorted(src.glob("*.[ch]")):
        text = re.sub(r"/\*.*?\*/", " ", path.read_text(), flags=re.S)
        for body, name in _TYPEDEF.findall(re.sub(r"//[^\n]*", " ", text)):
            members = []
            for decl in (" ".join(d.split()) for d in body.split(";")):
                if decl:
                    mo = re.fullmatch(r"((?:const |unsigned |signed )*\w+) (.*)", decl)
                    assert mo, f"{path.name}: {name}: member {decl!r} not understood"
                    members += [(mo.group(1), d.strip()) for d in mo.group(2).split(",")]
            out[name] = members
    return out


def _leaves(structs: dict, typ: str, prefix: str) -> list:
    """The member designators of the scalars and arrays of a struct type, nested structs expanded."""
    out = []
    for mtype, decl in structs[typ]:
        mo = re.fullmatch(r"(\w+)((?:\[[^\]]*\])*)", decl)
        assert mo, f"{typ}: member {decl!r} (a pointer?) in a state"
        name = f"{prefix}{mo.group(1)}"
        out += _leaves(structs, mtype, name + ".") if mtype in structs and not mo.group(2) else [name]
    return out


def state_layout(spec, where: Path) -> list:
    """(name, offset, size) of every field of the model's serialised state, in order: the FMI layer's head
    (head.mode, ...), the values array (values[<variable>]) and the core (core.p.<parameter>, core.s.<field>,
    nested structs expanded, an array one field), the offsets and sizes from the compiler (a probe that
    includes the model's <MODEL>_model.c, linked with its other sources)."""
    from usmforce.builder.native import stage_sources
    src = where / "sources"
    stage_sources(spec, src, fuzz_guid(spec.model))
    structs = _structs(src)
    head, core = _leaves(structs, "usmf_Head", ""), _leaves(structs, "Core", "")
    lines = ['#include <stddef.h>', '#include <stdio.h>', f'#include "{spec.model}_model.c"', '#include "usmf_core.h"',
             "int main(void)", "{", '    printf("%zu %zu\\n", sizeof(usmf_Head), sizeof(Core));']
    lines += [f'    printf("%zu %zu\\n", offsetof(usmf_Head, {m}), sizeof(((usmf_Head *)0)->{m}));' for m in head]
    lines += [f'    printf("%zu %zu\\n", offsetof(Core, {m}), sizeof(((Core *)0)->{m}));' for m in core]
    lines += ["    return 0;", "}", ""]
    probe = where / "layout_probe.c"
    probe.write_text("\n".join(lines))
    others = [str(c) for c in sorted(src.glob("*.c")) if c.name != f"{spec.model}_model.c"]
    exe = where / "layout_probe"
    proc = subprocess.run(["gcc", "-std=c99", "-I", str(src), str(probe), *others, "-lm", "-o", str(exe)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, f"{spec.model}: the layout probe does not compile:\n{proc.stderr}"
    rows = [tuple(map(int, line.split())) for line in subprocess.run([str(exe)], capture_output=True, text=True,
                                                                    check=True).stdout.splitlines()]
    (head_size, core_size), rows = rows[0], rows[1:]
    values_at = SER_HEADER + _align16(head_size)
    core_at = _align16(_align16(head_size) + 8 * len(spec.variables)) + SER_HEADER
    out = [(f"head.{m}", SER_HEADER + off, size) for m, (off, size) in zip(head, rows)]
    out += [(f"values[{v.name}]", values_at + 8 * i, 8) for i, v in enumerate(spec.variables)]
    out += [(f"core.{m}", core_at + off, size) for m, (off, size) in zip(core, rows[len(head):])]
    return out, SER_HEADER + _align16(core_at - SER_HEADER + core_size)


def _field_outcomes(stdout: str) -> list:
    """(offset, width, refused) of every variant of the class "fields" (state_fuzz.c)."""
    return [(int(m[1]), int(m[2]), m[3] == "1") for m in re.finditer(r"^field (\d+) (\d+) ([01])$", stdout, re.M)]


#: the models whose core's state check validates every field of its state in Step Mode (each field of
#: core.s must have a refused corruption), and the fields of theirs that no check can refuse, with why
FIELD_CHECKED_CORES = ("USMPlant", "ForceReference")
FREE_FIELDS = {
    ("USMPlant", "core.s.noise.mt"): "every 32-bit word is a possible word of an MT19937 key (the one impossible "
                                     "key, all zero, is refused: usmf_pyrandom_check, random_bodies)",
}


def required(model: str, base: str, field: str) -> bool:
    """Whether some corruption of `field` must be refused: the FMI layer's head and values always; the core
    (its parameters and state) from a base in Step Mode, where it is used (in Initialization Mode the core is
    rebuilt from the parameters at fmi2ExitInitializationMode); of the core's state every field of the
    FIELD_CHECKED_CORES, less FREE_FIELDS. A law's state check validates what <L>_init derives from its
    parameters, its flags and bounded estimates, not its dynamic values (which need not be finite: a NaN u
    is a failed step, binding_controller.c), so its core.s fields are not required one by one."""
    if field.startswith(("head.", "values[")):
        return True
    if base != "step" or (model, field) in FREE_FIELDS:
        return False
    return field.startswith("core.p.") or model in FIELD_CHECKED_CORES


def unrefused_fields(layout, outcomes, need) -> list:
    """The fields `need(name)` of the layout without a refused variant (a variant is a field's if it lies
    inside it), each with the number of its variants (0: the fuzz does not reach it)."""
    out = []
    for name, off, size in layout:
        if need(name):
            mine = [refused for o, w, refused in outcomes if off <= o and o + w <= off + size]
            if not any(mine):
                out.append(f"{name} ({len(mine)} variants, none refused)")
    return out


def test_a_field_nobody_validates_is_named():
    """The per-field rule on a made-up layout: a field none of whose corruptions was refused, or that no
    variant reached, is named; one refused corruption is enough."""
    layout = [("head.mode", 80, 4), ("core.s.x", 96, 8), ("core.s.y", 104, 8), ("core.s.flag", 112, 4)]
    outcomes = [(80, 4, True), (96, 4, False), (96, 8, True), (104, 4, False), (104, 8, False), (108, 4, False)]
    assert unrefused_fields(layout, outcomes, lambda name: True) == [
        "core.s.y (3 variants, none refused)", "core.s.flag (0 variants, none refused)"]
    assert unrefused_fields(layout, outcomes, lambda name: name.startswith("head.")) == []


def _tallies(stdout: str) -> dict:
    return {m[1]: (int(m[2]), int(m[3]), int(m[4]))
            for m in re.finditer(r"^(\w+) variants (\d+) refused (\d+) accepted (\d+)$", stdout, re.M)}


@pytest.fixture(scope="module")
def layouts(drivers, tmp_path_factory) -> dict:
    """model -> (state_layout, the size of its serialised state)."""
    where = tmp_path_factory.mktemp("layouts")
    with ThreadPoolExecutor(2) as pool:
        found = list(pool.map(lambda s: state_layout(s, where / s.model), [spec for spec, _ in drivers.values()]))
    return dict(zip(drivers, found))


def _models() -> list:
    from usmforce.builder.native_sources import specs
    return [s.model for s in specs()]


@pytest.mark.parametrize("base", ["step", "init"])
@pytest.mark.parametrize("model", _models())
def test_hostile_states_are_refused_or_harmless(model, base, drivers, base_states, layouts, tmp_path):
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
    # and field by field: every field that must be checked (required) has a refused corruption, so that a
    # field added to a state and validated by nobody fails here, by name
    layout, size = layouts[model]
    assert size == base_states[model].stat().st_size, (model, size, "the layout is not the state's")
    missing = unrefused_fields(layout, _field_outcomes(proc.stdout), lambda name: required(model, base, name))
    assert not missing, (f"{model} ({base} base): no hostile value refused in the state field(s) {missing}: add its "
                         f"check to the model's <Model>_check_state (or, if no value can be refused, to FREE_FIELDS "
                         f"in {Path(__file__).name} with the reason)")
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
