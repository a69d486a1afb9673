"""Source-code FMUs that link together (issue 24 item 5): what a tool importing several source FMUs
into one program builds (Simulink's and Dymola's source-code FMU import; docs/other-tools.md).

Every native FMU's `sources/`, as its FMU ships them, compiled with -DFMI2_FUNCTION_PREFIX=<MODEL>_
(the FMI 2.0 header's mechanism): `nm` finds no defined external name without the model's prefix
(without the macro: none but the 34 fmi2 functions a binary exports); all seven models' objects
link into ONE executable, tests/native/fmi_host.c built with -DUSMF_HOST_LINKED (host_platform.h,
linked_fmus.c: the host loads no file), and its paper loop of every law in both master orders
prints the rows of the same host source loading the shipped linux64 binaries, byte for byte (same
machine, same libm: docs/native.md "Across platforms"). The check fails on a broken input: a
helper left out of a header's name list is found by nm, and two models carrying it do not link.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from conftest import FMU_DIR, PAPER_LOOP_STEPS, paper_loop_args, run_host

HERE = Path(__file__).resolve().parent
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]


def need_gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None or shutil.which("nm") is None:
        pytest.skip("gcc and nm (binutils) are needed")
    return gcc


def compile_sources(src: Path, objdir: Path, prefix: str | None, only=None) -> list[Path]:
    """Every .c file of `src` (or those named in `only`) on its own (-c), the fmi2 functions prefixed
    with `prefix` if given."""
    objdir.mkdir(parents=True, exist_ok=True)
    defs = [f"-DFMI2_FUNCTION_PREFIX={prefix}"] if prefix else []
    objs = []
    for c in sorted(src / n for n in only) if only else sorted(src.glob("*.c")):
        obj = objdir / (c.stem + ".o")
        cmd = [need_gcc(), *CFLAGS, *defs, "-I", str(src), "-c", "-o", str(obj), str(c)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, " ".join(cmd) + "\n" + proc.stderr
        objs.append(obj)
    return objs


def defined_globals(objs) -> set[str]:
    """The external names the objects define (nm: global, defined; any type)."""
    proc = subprocess.run(["nm", "-g", "--defined-only", "-P", *map(str, objs)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return {ln.split()[0] for ln in proc.stdout.splitlines() if ln.strip() and not ln.endswith(":")}


def unprefixed(model: str, objs) -> list[str]:
    return sorted(s for s in defined_globals(objs) if not s.startswith(model + "_"))


def models() -> list[str]:
    found = sorted(p.stem for p in (FMU_DIR / "native").glob("*.fmu"))
    if not found:
        pytest.fail(f"no native FMUs in {FMU_DIR / 'native'}: run `usmforce build` (make test does)")
    return found


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> dict:
    """Each native FMU unzipped; its sources compiled with the prefix; the linked host and the
    loading host (the same fmi_host.c)."""
    gcc = need_gcc()
    where = tmp_path_factory.mktemp("linked")
    out = {"dirs": {}, "objs": {}}
    for model in models():
        with zipfile.ZipFile(FMU_DIR / "native" / f"{model}.fmu") as zf:
            zf.extractall(where / model)
        out["dirs"][model] = where / model
        out["objs"][model] = compile_sources(where / model / "sources", where / "obj" / model, f"{model}_")
    any_sources = where / models()[0] / "sources"   # the standard's fmi2FunctionTypes.h
    table = where / "linked_fmus.o"
    listed = " ".join(f"X({m})" for m in models())
    host = where / "fmi_host_linked.o"
    for cmd in ([gcc, *CFLAGS, "-I", str(any_sources), f"-DLINKED_MODELS(X)={listed}", "-c", "-o", str(table),
                 str(HERE / "linked_fmus.c")],
                [gcc, *CFLAGS, "-DUSMF_HOST_LINKED", "-c", "-o", str(host), str(HERE / "fmi_host.c")],
                [gcc, "-o", str(where / "fmi_host_linked"), str(host), str(table),
                 *[str(o) for m in models() for o in out["objs"][m]], "-lm"],
                [gcc, *CFLAGS, "-o", str(where / "fmi_host"), str(HERE / "fmi_host.c"), "-ldl", "-lm"]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr, " ".join(cmd) + "\n" + proc.stderr
    out["linked"], out["loading"] = where / "fmi_host_linked", where / "fmi_host"
    return out


def test_every_external_name_of_each_models_sources_carries_the_model_prefix(build, tmp_path):
    for model, objs in build["objs"].items():
        assert unprefixed(model, objs) == [], model
    # without FMI2_FUNCTION_PREFIX the fmi2 functions keep the standard's names (what a binary exports);
    # usmf_fmi2.c is the one file that includes fmi2Functions.h
    model = "BCITSMC"
    plain = compile_sources(build["dirs"][model] / "sources", tmp_path / "plain", None, ["usmf_fmi2.c"])
    names = unprefixed(model, plain + [o for o in build["objs"][model] if o.name != "usmf_fmi2.o"])
    assert len(names) == 34 and all(n.startswith("fmi2") for n in names), names


def test_the_check_finds_a_helper_without_the_prefix_and_two_models_with_it_do_not_link(build, tmp_path):
    """The broken input: a helper added to common.c but not to common.h's name list."""
    objs = {}
    for model in ("BCITSMC", "PIDC"):
        src = tmp_path / model
        shutil.copytree(build["dirs"][model] / "sources", src)
        with open(src / "common.c", "a") as fp:
            fp.write("\ndouble usm_half(double x) { return 0.5 * x; }\n")
        common = compile_sources(src, tmp_path / "obj" / model, f"{model}_", ["common.c"])
        objs[model] = [o for o in build["objs"][model] if o.name != "common.o"] + common
        assert unprefixed(model, objs[model]) == ["usm_half"]
    proc = subprocess.run([need_gcc(), "-shared", "-o", str(tmp_path / "both.so"),
                           *map(str, objs["BCITSMC"] + objs["PIDC"]), "-lm"], capture_output=True, text=True)
    assert proc.returncode != 0 and "multiple definition of `usm_half'" in proc.stderr, proc.stderr


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
def test_all_models_linked_into_one_host_run_the_paper_loop_of_every_law_as_the_shipped_binaries(build, mode,
                                                                                                tmp_path):
    from usmforce.controllers import LAWS
    dirs = build["dirs"]
    for law in LAWS:
        args = paper_loop_args(law, dirs, mode)
        shipped = run_host([str(build["loading"]), *args], tmp_path / f"{law}_shipped.csv", timeout=120)
        # the linked host loads nothing: a model is named by its identifier alone
        linked_args = [Path(a).stem if prev == "--so" else a for prev, a in zip([""] + args, args)]
        assert linked_args.count("USMPlant") == 1 and not any(a.endswith(".so") for a in linked_args)
        linked = run_host([str(build["linked"]), *linked_args], tmp_path / f"{law}_linked.csv", timeout=120)
        assert len(shipped.splitlines()) == PAPER_LOOP_STEPS + 2, law
        assert linked == shipped, f"{law} {mode}: the linked sources' rows differ from the shipped binaries'"
