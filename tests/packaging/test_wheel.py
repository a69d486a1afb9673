"""The wheel works on its own: installed into a fresh venv, from an empty folder, it builds the
FMUs, runs a paper scenario, a suite, a batch and check-controller, and writes nothing outside
that folder (not into the installed package, not into this checkout).

The venv gets the wheel and its dependencies only (no checkout on its path; the commands run
with the empty folder as the current directory). The dependencies are not downloaded and unpacked
again (430 MB, most of this test's time): the packages of the wheel's `Requires-Dist` and theirs,
resolved with their extras and markers from this test's own environment, are linked into one folder
that a .pth file of the venv names, and pip then installs the wheel with its requirements satisfied by
them (`--no-index`: a requirement not met there fails the install; an import the wheel does not declare
fails the commands, as the packages of the test extra are not in that folder). The commands see the host C compiler only
(gcc, as, ld): the wheel's shipped sources build the linux64 and x86_64-linux binaries here; the cross
builds (win64, aarch64) are tests/native's. Python's own byte-code caches (__pycache__) and
matplotlib's font cache (MPLCONFIGDIR, pointed into the test's folder) are not the project's output and
are left out of the comparison.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import venv
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from conftest import ROOT

HOST_TOOLS = ("gcc", "cc", "as", "ld")   # what the native build calls on linux64 (those found)


def _tree(root: Path) -> dict:
    out = {}
    for p in root.rglob("*"):
        if "__pycache__" in p.parts or not p.is_file():
            continue
        st = p.stat()
        out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def _requires(wheel: Path) -> list[str]:
    """The Requires-Dist lines of the wheel's METADATA."""
    with zipfile.ZipFile(wheel) as zf:
        name, = (n for n in zf.namelist() if n.endswith(".dist-info/METADATA"))
        text = zf.read(name).decode()
    return [line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("Requires-Dist:")]


def _closure(requirements: list[str]) -> list[metadata.Distribution]:
    """The installed distributions of `requirements` and of theirs, with extras and environment markers."""
    out, todo, seen = [], [(r, "") for r in requirements], set()
    while todo:
        text, extra = todo.pop()
        req = Requirement(text)
        if req.marker is not None and not req.marker.evaluate({"extra": extra}):
            continue
        dist = metadata.distribution(req.name)
        key = (dist.metadata["Name"].lower(), tuple(sorted(req.extras)))
        if key in seen:
            continue
        seen.add(key)
        if all(d.metadata["Name"] != dist.metadata["Name"] for d in out):
            out.append(dist)
        for extra_name in ("", *sorted(req.extras)):
            todo += [(r, extra_name) for r in dist.requires or []]
    return out


def _link_dependencies(wheel: Path, folder: Path) -> None:
    """Link the top-level files and folders of the wheel's dependency closure (this environment's) into `folder`."""
    folder.mkdir()
    for dist in _closure(_requires(wheel)):
        for top in {f.parts[0] for f in dist.files or [] if ".." not in f.parts}:
            target = Path(dist.locate_file(top))
            if target.exists() and not (folder / top).exists():
                (folder / top).symlink_to(target)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    # setuptools builds in the checkout's build/lib and keeps what an earlier build copied there: a module moved or
    # deleted since would still ship in the wheel (setuptools' scratch folders; build/ also holds other tools, e.g.
    # the OMSimulator .ci/run unpacks, which stay)
    for scratch in [ROOT / "build" / "lib", *(ROOT / "build").glob("bdist.*")]:
        shutil.rmtree(scratch, ignore_errors=True)
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
                       capture_output=True, text=True, timeout=300, cwd=tmp)
    assert p.returncode == 0, p.stderr
    wheel, = dist.glob("usmforce-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    _link_dependencies(wheel, tmp / "deps")
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (Path(site) / "usmforce_test_dependencies.pth").write_text(f"{tmp / 'deps'}\n")
    p = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-index", str(wheel)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    for extra in ("pytest", "pandas"):   # the test extra is not the wheel's: not importable there
        assert subprocess.run([str(py), "-c", f"import {extra}"], capture_output=True).returncode != 0, extra
    tools = tmp / "host_tools"     # the host compiler only: no cross compiler on the commands' PATH
    tools.mkdir()
    for tool in HOST_TOOLS:
        found = shutil.which(tool)
        if found:
            (tools / tool).symlink_to(Path(found).resolve())
    assert (tools / "gcc").exists() or (tools / "cc").exists(), "no C compiler: the wheel's native build needs one"
    return env_dir, tools, wheel


@pytest.mark.long
def test_wheel_alone_runs_everything_from_an_empty_folder(installed, tmp_path):
    installed, tools, wheel = installed
    # one test per wheel: two xdist workers would each build one in the checkout's build/ at once
    with zipfile.ZipFile(wheel) as zf:   # the C templates of the native build and new-controller's are shipped,
        names = set(zf.namelist())       # the benchmarks and the libcosim route (benchmarks/, a checkout's) not
    for name in ("model.c.tmpl", "binding_controller.c", "binding_plant.c", "binding_reference.c"):
        assert f"usmforce/builder/templates/{name}" in names, name
    for name in ("law.py.tmpl", "law.c.tmpl", "law.h.tmpl", "standalone.py.tmpl", "standalone_test.py.tmpl",
                 "test_law.py.tmpl"):
        assert f"usmforce/tools/templates/{name}" in names, name
    assert not [n for n in names if n.startswith("benchmarks/") or "libcosim" in n or "/bench/" in n]
    work = tmp_path / "work"
    work.mkdir()
    env = {"PATH": f"{installed / 'bin'}:{tools}", "HOME": str(tmp_path / "home"),
           "MPLCONFIGDIR": str(tmp_path / "mpl"), "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir()
    exe = str(installed / "bin" / "usmforce")
    checkout_outputs = {d: _tree(ROOT / d) if (ROOT / d).is_dir() else {} for d in ("fmus", "ssp", "results")}
    venv_before = _tree(installed)

    def cli(*args, timeout=300):
        p = subprocess.run([exe, *args], capture_output=True, text=True, cwd=work, env=env, timeout=timeout)
        assert p.returncode == 0, f"usmforce {' '.join(args)}: {p.stdout[-1500:]}{p.stderr[-1500:]}"
        assert "Traceback" not in p.stderr
        return p.stdout

    cli("build")
    assert sorted(f.name for f in (work / "fmus").glob("*.fmu")) == sorted(
        ["USMPlant.fmu", "ForceReference.fmu", "BCITSMC.fmu", "ITSMC.fmu", "SMCC.fmu", "PIDC.fmu", "FPI.fmu"])
    assert (work / "ssp" / "usmforce.ssp").is_file() and (work / "ssp" / "SystemStructure.ssd").is_file()
    out = cli("run", "paper/base", "--stop-time", "1.5")
    assert "e_rms" in out and (work / "results" / "base" / "metrics.json").is_file()
    (work / "mini_suite.toml").write_text('title = "mini"\nbase = "paper/base"\nmodes = ["gauss-seidel", "jacobi"]\n'
                                          '[[runs]]\nid = "short"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n')
    cli("suite", str(work / "mini_suite.toml"))
    assert (work / "results" / "mini_suite" / "table.md").is_file()
    assert {p.name for p in (work / "results" / "mini_suite").iterdir() if p.is_dir()} == {"short", "short_jacobi"}
    (work / "short.toml").write_text('base = "paper/base"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n')
    (work / "mini_sweep.toml").write_text('base = "short.toml"\n[axes]\nvariant = ["BCITSMC", "PIDC"]\n')
    cli("batch", "mini_sweep.toml", "--workers", "2")
    assert "2 done" in (work / "results" / "batch" / "mini_sweep" / "batch.md").read_text()
    out = cli("check-controller", "fmus/PIDC.fmu", "--workers", "2")
    assert "PASS" in out
    # outside a checkout new-controller writes a standalone pythonfmu project into the current folder
    fresh = tmp_path / "fresh"    # ... and from an empty folder its test passes with what the wheel installs
    fresh.mkdir()                 # (no pytest: `python test_mypi.py`; check-controller builds its system once
    p = subprocess.run([exe, "new-controller", "MYPI"], capture_output=True, text=True, cwd=fresh, env=env)
    assert p.returncode == 0 and "class MYPI(Fmi2Slave)" in (fresh / "mypi.py").read_text(), p.stderr
    p = subprocess.run([str(installed / "bin" / "python"), "test_mypi.py"], capture_output=True, text=True,
                       cwd=fresh, env=env, timeout=600)   # into the user's cache, ~/.cache/usmforce)
    assert p.returncode == 0 and "test_mypi: check-controller PASS" in p.stdout, p.stdout[-1500:] + p.stderr[-1500:]
    assert sorted(x.name for x in fresh.iterdir()) == ["mypi.py", "test_mypi.py"]   # the folder untouched
    # the shipped scenario files are found from here, and `init` copies them for editing
    cli("init")
    assert (work / "scenarios" / "paper" / "base.toml").is_file()
    # the benchmarks run from a checkout only: the installed package says so
    p = subprocess.run([exe, "bench"], capture_output=True, text=True, cwd=work, env=env, timeout=120)
    assert p.returncode == 2 and "source checkout" in p.stderr and "Traceback" not in p.stderr, p.stdout + p.stderr

    assert _tree(installed) == venv_before, "something was written into the installed venv"
    for d, before in checkout_outputs.items():
        after = _tree(ROOT / d) if (ROOT / d).is_dir() else {}
        assert after == before, f"something was written into the checkout's {d}/"
    assert not list((tmp_path / "tmp").iterdir()), "temporary files were left behind"
