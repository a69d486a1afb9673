"""A second, independent FMI checker and master: fmu-manipulation-toolbox 2.0 (issue 13, item 6).

- `fmutool -input F.fmu -check` (its XSD schema check and its semantic checks of the FMI 2.0
  rules, sections 2.2.7/2.2.8) passes every built FMU; that it does catch a violation is shown on
  a copy with one broken rule;
- the system as one FMU container (`fmucontainer`, the toolbox's own co-simulation master in a
  native binary, run by FMPy's simulate_fmu): its parallel mode equals the project's Jacobi master
  and its sequential mode, with the FMUs listed controller, reference, plant, equals the
  Gauss-Seidel master, bit for bit. The container applies no SSP parameter binding; the values
  bound by the generated SSD are the FMUs' defaults, so the systems compared are the same.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

import fmu_manipulation_toolbox  # noqa: F401  (the `test` extra of pyproject.toml installs it)

from conftest import FMU_DIR, ROOT, fmu_path
from usmforce.cosim.master import simulate
from usmforce.ssp.read import SspFolder
from usmforce.cosim.system import component_specs

BIN = Path(sys.executable).parent
H, STOP = 1e-3, 1.0


def _tool(name: str) -> str:
    exe = BIN / name
    return str(exe) if exe.is_file() else shutil.which(name) or pytest.fail(f"{name} (fmu-manipulation-toolbox) not found")


def test_fmutool_check_passes_every_built_fmu(built_fmus):
    fmus = list(built_fmus.values()) + sorted((FMU_DIR / "native").glob("*.fmu"))   # both flavours
    procs = {f.name: subprocess.Popen([_tool("fmutool"), "-input", str(f), "-check"], stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True) for f in fmus}
    for name, proc in procs.items():
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, f"{name}:\n{out}"
        assert "This FMU seems to be compliant with FMI-2.0." in out, f"{name}:\n{out}"
        assert "No semantic error against the FMI-2 standard." in out and "ERROR" not in out, f"{name}:\n{out}"


def test_fmutool_check_does_catch_a_broken_rule(tmp_path):
    """A start value on the calculated output x (FMI 2.0 section 2.2.7 forbids it)."""
    bad = tmp_path / "USMPlant.fmu"
    with zipfile.ZipFile(fmu_path("USMPlant")) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                head, sep, tail = text.partition('name="x"')
                tail = tail.replace('<Real unit="m"/>', '<Real unit="m" start="0.0"/>', 1)
                data = (head + sep + tail).encode()
            zout.writestr(info, data)
    proc = subprocess.run([_tool("fmutool"), "-input", str(bad), "-check"], capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Variable 'x': a start value is not allowed (initial=calculated)" in out, out


# ---- the system as an FMU container -----------------------------------------------------------------
LINKS = [["ForceReference.fmu", "f_ref", "BCITSMC.fmu", "f_ref"], ["USMPlant.fmu", "x", "BCITSMC.fmu", "x"],
         ["USMPlant.fmu", "f", "BCITSMC.fmu", "f"], ["BCITSMC.fmu", "u", "USMPlant.fmu", "u"]]
OUTPUTS = {"f_ref": ("ForceReference.fmu", "reference.f_ref"), "u": ("BCITSMC.fmu", "controller.u"),
           "x": ("USMPlant.fmu", "plant.x"), "f": ("USMPlant.fmu", "plant.f"), "f_true": ("USMPlant.fmu", "plant.f_true")}


@pytest.fixture(scope="module")
def master_runs():
    with SspFolder(ROOT / "ssp" / "usmforce.ssp") as folder:
        specs = component_specs(folder.ssd(), {})
        return {mode: simulate(specs, STOP, H, mode=mode) for mode in ("jacobi", "gauss-seidel")}


def container(where: Path, name: str, sequential: bool, order: list[str]) -> Path:
    for fmu in order:
        shutil.copy(fmu_path(Path(fmu).stem), where / fmu)
    desc = {"name": f"{name}.fmu", "sequential": sequential, "auto_link": False, "auto_input": False,
            "auto_output": False, "step_size": H, "fmu": order, "link": LINKS,
            "output": [[fmu, var, port] for port, (fmu, _) in OUTPUTS.items() for var in [port]]}
    (where / f"{name}.json").write_text(json.dumps(desc))
    proc = subprocess.run([_tool("fmucontainer"), "-container", f"{name}.json", "-fmu-directory", "."],
                          cwd=where, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and (where / f"{name}.fmu").is_file(), proc.stdout + proc.stderr
    return where / f"{name}.fmu"


def run_container(fmu: Path):
    messages = []
    r = simulate_fmu(str(fmu), stop_time=STOP, step_size=H, output_interval=H, output=list(OUTPUTS),
                     logger=lambda *a: messages.append(a))
    assert len(r) == round(STOP / H) + 1 and np.array_equal(r["time"], np.arange(len(r)) * H)
    return r


@pytest.mark.parametrize("mode,sequential", [("jacobi", False), ("gauss-seidel", True)])
def test_fmu_container_equals_the_master(tmp_path, master_runs, mode, sequential):
    order = ["BCITSMC.fmu", "ForceReference.fmu", "USMPlant.fmu"]  # controller, reference, plant
    r = run_container(container(tmp_path, f"usmforce_{mode.replace('-', '_')}", sequential, order))
    m = master_runs[mode]
    for port, (_, column) in OUTPUTS.items():
        mine, theirs = r[port], m.column(column)
        if port == "u" and mode == "gauss-seidel":  # reported one communication point after it was computed
            assert mine[0] == 0.0
            mine, theirs = mine[1:], theirs[:-1]
        assert np.array_equal(mine, theirs), (mode, port)
    assert np.ptp(m.column("plant.f")) > 0.05
    other = master_runs["gauss-seidel" if mode == "jacobi" else "jacobi"].column("plant.f_true")
    assert not np.array_equal(r["f_true"], other)  # the two modes really differ
