"""Components are found by their interface, not their names: an SSD whose plant, controller and
reference are called `plant+1`, `MyLaw` and `Ref` runs, is measured, recorded, plotted and takes
a controller FMU exactly as the shipped one (issue 23, point 3)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import usmforce
from conftest import FMU_DIR, ROOT, SSP_DIR

NAMES = {"plant": "plant+1", "controller": "MyLaw", "reference": "Ref"}


@pytest.fixture(scope="module")
def renamed(tmp_path_factory, ssp_folder):
    dest = tmp_path_factory.mktemp("renamed") / "ssp"
    shutil.copytree(SSP_DIR, dest, ignore=shutil.ignore_patterns("native", "*.ssp"))
    for ssd in dest.glob("*.ssd"):
        text = ssd.read_text()
        for old, new in NAMES.items():
            for attr in ("name", "startElement", "endElement"):
                text = text.replace(f'{attr}="{old}"', f'{attr}="{new}"')
        ssd.write_text(text)
    assert 'name="plant"' not in (dest / "SystemStructure.ssd").read_text()
    return dest


CHANGES = {"controller.k_1": 0.2, "command_delay": 1, "dropout": [1.0], "plant.seed": 3}


def test_a_renamed_system_gives_the_shipped_system_s_numbers_under_its_own_column_names(renamed, tmp_path):
    ref = usmforce.simulate("paper/base", changes=CHANGES, stop_time=2)
    r = usmforce.simulate("paper/base", changes={**CHANGES, "system": str(renamed)}, stop_time=2, out=tmp_path,
                          figure=True)
    assert r.names == ["time"] + [n.replace("plant.", "plant+1.").replace("controller.", "MyLaw.")
                                  .replace("reference.", "Ref.") for n in ref.names[1:]]
    assert np.array_equal(r.data, ref.data)            # overrides, delay and dropout reached the right components
    assert r.metrics["measured"] == ref.metrics["measured"] and r.metrics["limits"] == ref.metrics["limits"]
    assert np.array_equal(r.column("plant.f"), r.column("plant+1.f"))   # a role finds its component's column
    prov = json.loads((tmp_path / "base" / "provenance.json").read_text())
    assert prov["components"]["MyLaw"]["parameters"]["k_1"] == 0.2 and prov["components"]["plant+1"]["parameters"]["seed"] == 3
    assert (tmp_path / "base" / "force.png").stat().st_size > 10_000


def test_a_controller_fmu_replaces_the_component_with_the_controller_interface(renamed):
    changes = {"controller_fmu": str(FMU_DIR / "PIDC.fmu")}
    ref = usmforce.simulate("paper/base", changes=changes, stop_time=1, metrics_window=(0.5, 1))
    r = usmforce.simulate("paper/base", changes={**changes, "system": str(renamed)}, stop_time=1, metrics_window=(0.5, 1))
    assert np.array_equal(r.data, ref.data)


def test_the_command_line_runs_a_renamed_system_and_records_chosen_outputs_by_role(renamed, tmp_path):
    p = subprocess.run([sys.executable, "-m", "usmforce.cli", "run", "paper/base", "--set", f"system='{renamed}'",
                        "--stop-time", "1", "--output-variables", "plant.x", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    header = (tmp_path / "base" / "timeseries.csv").read_text().splitlines()[0]
    assert header == '"time","Ref.f_ref","MyLaw.u","plant+1.f","plant+1.f_true","plant+1.x"'


def test_an_explicit_role_map_is_checked_against_the_interface(renamed):
    with pytest.raises(usmforce.UsmforceError, match=r"roles.plant = 'MyLaw': the component lacks the plant "
                                                     r"interface \(inputs u; outputs x, f, x_true, v_true, f_true\)"):
        usmforce.simulate("paper/base", changes={"system": str(renamed), "roles": {"plant": "MyLaw"}}, stop_time=1)
    r = usmforce.simulate("paper/base", changes={"system": str(renamed), "roles": {"plant": "plant+1"}}, stop_time=0.5,
                          metrics_window=(0.1, 0.5))
    assert r.meta["roles"] == NAMES
