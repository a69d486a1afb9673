"""Component names with characters pythonfmu mishandles in paths (issue 13, item 4).

pythonfmu 0.7.0 decodes only %20 in the resource URI FMPy passes (Path.as_uri encodes '+' as
%2B, '%' as %25); the master used to put the component name into each FMU's temporary unpack
folder, so an SSD component called `plant+1` made pythonfmu's class lookup return NULL and the
host process segfaulted. Now the folder name carries a sanitised label only; the run under the
odd names must equal the run of the same SSD with the usual names, bit for bit.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, fmu_path
from usmforce.fmi.fmu import FmuError, FmuInstance, folder_label

RENAMED = {"plant": "a+b", "controller": "a%b", "reference": "a b"}
STOP = 0.2

# Run in a child process: before the fix the odd names crashed the interpreter (SIGSEGV), which
# must fail this test, not end the test session.
CHILD = r"""
import json, sys
from usmforce.cosim.master import simulate
from usmforce.ssp.read import SspFolder
from usmforce.cosim.system import component_specs
with SspFolder(sys.argv[1]) as folder:
    specs = component_specs(folder.ssd(), {})
res = simulate(specs, float(sys.argv[2]), 1e-3)
json.dump({"names": res.names, "data": res.data.tolist()}, sys.stdout)
"""


def _ssd_folder(where: Path, renamed: dict) -> Path:
    where.mkdir()
    (where / "resources").symlink_to(ROOT / "ssp" / "resources", target_is_directory=True)
    text = (ROOT / "ssp" / "SystemStructure.ssd").read_text()
    for old, new in renamed.items():
        for attr in ("name", "startElement", "endElement"):
            text = text.replace(f'{attr}="{old}"', f'{attr}="{new}"')
    (where / "SystemStructure.ssd").write_text(text)
    return where


def _run(folder: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, str(folder), repr(STOP)], capture_output=True,
                          text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, f"master run exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout)


def test_odd_component_names_run_and_equal_the_usual_names(tmp_path):
    odd = _run(_ssd_folder(tmp_path / "odd", RENAMED))
    usual = _run(_ssd_folder(tmp_path / "usual", {}))
    back = {new: old for old, new in RENAMED.items()}
    names = [n if n == "time" else f"{back[n.rsplit('.', 1)[0]]}.{n.rsplit('.', 1)[1]}" for n in odd["names"]]
    assert names == usual["names"]
    assert {n.rsplit(".", 1)[0] for n in odd["names"][1:]} == set(RENAMED.values())
    assert np.array_equal(np.array(odd["data"]), np.array(usual["data"]))  # bit for bit


@pytest.mark.parametrize("name", ["a+b", "a%b", "a b", "plant/../x", "ü"])
def test_folder_label_keeps_only_safe_characters(name):
    label = folder_label(name)
    assert label and set(label) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


def test_temporary_folder_pythonfmu_cannot_read_is_refused_with_a_clear_error(tmp_path, monkeypatch):
    bad = tmp_path / "tmp+dir"
    bad.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(bad))
    with pytest.raises(FmuError) as exc:
        FmuInstance(fmu_path("USMPlant"), "plant")
    msg = str(exc.value)
    assert msg.startswith("FMU 'plant' (USMPlant.fmu): the temporary folder") and "'+'" in msg and "TMPDIR" in msg
    assert not any(bad.iterdir())  # the extraction folder was removed again
