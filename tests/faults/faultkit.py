"""Helpers of the fault tests: the CLI in a subprocess with a private temp folder, fault-injection
controller FMUs built with pythonfmu, crafted archives.

A fault FMU is a minimal `Fmi2Slave` with the controller interface (inputs x, f, f_ref, output u):
u = clip(K (f_ref - f), +/-10 V) until `t_fault`, then, by `kind`:
  0 NaN      u = nan
  1 FALSE    do_step returns False (pythonfmu answers fmi2Discard)
  2 RAISE    do_step raises ValueError (pythonfmu answers fmi2Fatal and logs the exception)
  3 DRIVE    u = u_fault, a finite command that drives the stage out of its travel
pythonfmu runs every FMU of a process in one interpreter: each FMU gets a unique class (and
module) name, so that two of them never clash.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

from conftest import ROOT

BASE = ROOT / "scenarios" / "paper" / "base.toml"
NAN, FALSE, RAISE, DRIVE = 0, 1, 2, 3

SOURCE = '''"""Fault-injection controller for usmforce's fault tests (kind {kind})."""
import ctypes
import math

ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))  # PythonFMU#228, see usmforce.tools.build

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    description = "fault-injection controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.f = 0.0
        self.f_ref = 0.0
        self.u = 0.0
        self.t_fault = 0.5
        self.K = 10.0
        self.u_fault = -10.0
        for n in ("x", "f", "f_ref"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output))
        for n in ("t_fault", "K", "u_fault"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def do_step(self, t, h):
        if t >= self.t_fault - 1e-9:
            if {kind} == 0:
                self.u = math.nan
            elif {kind} == 1:
                return False
            elif {kind} == 2:
                raise ValueError("injected fault in do_step at t = %g s" % t)
            else:
                self.u = self.u_fault
            return True
        self.u = max(-10.0, min(10.0, self.K * (self.f_ref - self.f)))
        return True
'''


def build_fault_fmu(kind: int, folder: Path, label: str) -> Path:
    """Build one fault FMU in `folder`; its class/module name is unique in this process.

    Built in a fresh interpreter: once a pythonfmu FMU has run in this process, `pythonfmu` in
    sys.modules is the copy shipped inside that FMU (no binaries next to it), and its builder
    would write an FMU without binaries."""
    name = f"Fault{label}_{uuid.uuid4().hex[:8]}"
    src = folder / "src" / name
    src.mkdir(parents=True)
    script = src / f"{name}.py"
    script.write_text(SOURCE.format(name=name, kind=kind))
    code = "import sys; from pythonfmu.builder import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])"
    subprocess.run([sys.executable, "-c", code, str(script), str(folder)], check=True, capture_output=True,
                   cwd=src, timeout=120)
    fmu = folder / f"{name}.fmu"
    with zipfile.ZipFile(fmu) as zf:
        assert f"binaries/linux64/{name}.so" in zf.namelist() or not sys.platform.startswith("linux")
    return fmu


def cli(*args, tmpdir: Path, timeout: float = 300):
    """`usmforce ...` in a subprocess whose temporary folder is `tmpdir` (so it can be inspected); a hang (a FIFO
    opened before its stat) ends as subprocess.TimeoutExpired after `timeout` seconds, not as a stuck test."""
    tmpdir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmpdir))
    return subprocess.run([sys.executable, "-m", "usmforce.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=timeout)


def leftovers(tmpdir: Path) -> list:
    """usmforce_* temporary folders left behind in `tmpdir`."""
    return sorted(p.name for p in tmpdir.glob("usmforce_*"))


def scenario(folder: Path, name: str, body: str, stop: float = 1.0) -> Path:
    """A scenario file on the paper's base, `stop` seconds, metrics over the whole run; the pythonfmu FMUs
    unless the body names a system or flavour (the messages and statuses below are pythonfmu's; `usmforce
    run` would take the native FMUs when built)."""
    path = folder / f"{name}.toml"
    flavour = "" if ("system =" in body or "flavour =" in body) else 'flavour = "python"\n'
    path.write_text(f'base = "{BASE}"\nstop_time = {stop!r}\nmetrics_window = [0.0, {stop!r}]\n{flavour}{body}\n')
    return path


def one_clear_line(stderr: str) -> str:
    """The CLI's error: exactly one line, no traceback (warning lines before it, such as a likely unit slip, are
    not errors: left out)."""
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines(keepends=True) if ": warning: " not in line.split(" = ")[0]]
    assert len(lines) == 1 and lines[0].endswith("\n"), stderr
    return lines[0]


def with_entry(src: Path, dest: Path, name: str, data: bytes = b"written outside\n") -> Path:
    """A copy of the zip `src` with one more entry called exactly `name` (e.g. '../x' or '/tmp/x').

    zipfile keeps such names as given when writing; the entry is written under a placeholder of the
    same length and renamed in the raw bytes, so that no library normalises it on the way."""
    placeholder = "Q" * len(name)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr(placeholder, data)
    raw = dest.read_bytes()
    assert raw.count(placeholder.encode()) == 2  # local header and central directory
    dest.write_bytes(raw.replace(placeholder.encode(), name.encode()))
    with zipfile.ZipFile(dest) as zf:
        assert name in zf.namelist()
    return dest


@contextlib.contextmanager
def small_tmpfs(where: Path, size: str):
    """A tmpfs of `size` (e.g. "512k") mounted on the new folder `where` (a full disk on demand; mounting needs
    root: the test is skipped without it)."""
    import pytest
    where.mkdir()
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True,
                       text=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({p.stderr.strip() or p.returncode}): needs root")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)
