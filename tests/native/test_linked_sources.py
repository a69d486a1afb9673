"""Source-code FMUs that link together (issue 24 item 5): what a tool importing several source FMUs
into one program builds (Simulink's and Dymola's source-code FMU import; docs/other-tools.md).

Every native FMU's `sources/`, as its FMU ships them, compiled with -DFMI2_FUNCTION_PREFIX=<MODEL>_
(the FMI 2.0 header's mechanism): `nm` finds no defined external name without the model's prefix
(without the macro: none but the 34 fmi2 functions a binary exports); all seven models' objects
link into ONE executable, tests/native/fmi_host.c built with -DUSMF_HOST_LINKED (host_platform.h,
linked_fmus.c: the host loads no file), and its paper loop of every law in both master orders
prints the rows of the same host source loading the shipped linux64 binaries (the reference rows,
conftest.linux64_paper_loop), byte for byte (same machine, same libm: docs/native.md "Across platforms"). The check fails on a broken input: a
helper left out of a header's name list is found by nm, and two models carrying it do not link.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import FMU_DIR, MODES, first_difference, laws, made_once, paper_loop_args, run_host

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


@pytest.fixture(scope="session")
def build(tmp_path_factory, linux64_paper_loop) -> dict:
    """Each native FMU unzipped (linux64_paper_loop's); its sources compiled with the prefix; the linked host
    (fmi_host.c, as the reference rows' host); made once in the session (conftest.made_once)."""
    gcc = need_gcc()
    dirs = linux64_paper_loop.dirs

    def make(where: Path) -> None:
        for model in models():
            compile_sources(dirs[model] / "sources", where / "obj" / model, f"{model}_")
        any_sources = dirs[models()[0]] / "sources"   # the standard's fmi2FunctionTypes.h
        table = where / "linked_fmus.o"
        listed = " ".join(f"X({m})" for m in models())
        host = where / "fmi_host_linked.o"
        for cmd in ([gcc, *CFLAGS, "-I", str(any_sources), f"-DLINKED_MODELS(X)={listed}", "-c", "-o", str(table),
                     str(HERE / "linked_fmus.c")],
                    [gcc, *CFLAGS, "-DUSMF_HOST_LINKED", "-c", "-o", str(host), str(HERE / "fmi_host.c")],
                    [gcc, "-o", str(where / "fmi_host_linked"), str(host), str(table),
                     *[str(o) for m in models() for o in sorted((where / "obj" / m).glob("*.o"))], "-lm"]):
            proc = subprocess.run(cmd, capture_output=True, text=True)
            assert proc.returncode == 0 and not proc.stderr, " ".join(cmd) + "\n" + proc.stderr

    where = made_once(tmp_path_factory, "linked-sources", make)
    return {"dirs": dirs, "objs": {m: sorted((where / "obj" / m).glob("*.o")) for m in models()},
            "linked": where / "fmi_host_linked"}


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


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_all_models_linked_into_one_host_run_the_paper_loop_as_the_shipped_binaries(build, law, mode, tmp_path,
                                                                                    linux64_paper_loop):
    args = paper_loop_args(law, build["dirs"], mode)
    # the linked host loads nothing: a model is named by its identifier alone
    linked_args = [Path(a).stem if prev == "--so" else a for prev, a in zip([""] + args, args)]
    assert linked_args.count("USMPlant") == 1 and not any(a.endswith(".so") for a in linked_args)
    linked = run_host([str(build["linked"]), *linked_args], tmp_path / "linked.csv", timeout=120)
    differs = first_difference(f"{law} {mode}: the linked sources against the shipped binaries",
                               linux64_paper_loop.rows(law, mode), linked)
    assert differs is None, differs
