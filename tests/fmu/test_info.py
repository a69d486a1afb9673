"""`usmforce.fmutools.info`: an FMU's interface listed from its modelDescription.xml, checked
against the plant's own variable table (plant_fmu.stage.VARIABLES) and the design's controller
interface, and clear one-line errors for files that are not FMUs."""
from __future__ import annotations

import zipfile

import pytest

from conftest import FMU_DIR, fmu_path
from usmforce.plant import stage
from usmforce.fmi.fmu import FmuError
from usmforce.fmi.tools import info
from usmforce.runtime.interface import INTEGER

# FMI 2.0 causality/variability that usmforce's slaves declare for each table causality
CAUSALITY = {"parameter": ("parameter", "fixed"), "input": ("input", "continuous"),
             "output": ("output", "continuous")}


def variable_rows(text: str) -> dict[str, dict]:
    """Parse the variables table of info()'s text (description is the last, free-text column)."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Variables ("))
    header = lines[start + 1].split()
    assert header == ["name", "causality", "variability", "type", "unit", "start", "description"]
    rows = {}
    for line in lines[start + 2:]:
        if not line.strip():
            break
        cells = line.split(None, 6)
        rows[cells[0]] = dict(zip(header, cells))
    return rows


def dependencies(text: str) -> dict[str, str]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Output dependencies"))
    out = {}
    for line in lines[start + 1:]:
        name, _, rest = line.strip().partition(": ")
        out[name] = rest
    return out


def test_plant_info_matches_the_plant_variable_table():
    text = info(fmu_path("USMPlant"))
    assert "model name    USMPlant" in text
    assert "FMI version   2.0, co-simulation (model identifier USMPlant)" in text
    rows = variable_rows(text)
    assert list(rows) == [v.name for v in stage.VARIABLES]  # same names, same order, nothing extra
    for v in stage.VARIABLES:
        row = rows[v.name]
        assert (row["causality"], row["variability"]) == CAUSALITY[v.causality], v.name
        assert row["type"] == ("Integer" if v.type == INTEGER else "Real"), v.name
        # FMI 2.0 has no unit attribute on Integer variables: info shows '-' there
        assert row["unit"] == ("-" if v.type == INTEGER else v.unit), v.name
        if v.causality == "output":  # initial="calculated": computed at initialisation, no start value
            assert row["start"] == "-", v.name
        else:
            assert float(row["start"]) == v.start, v.name  # exact: the XML start round-trips the table's float
        assert row["description"] == v.description, v.name
    outputs = [v.name for v in stage.OUTPUTS]
    # the plant has no direct feedthrough (its outputs at t_k do not depend on u_k)
    assert dependencies(text) == {n: "none (no direct feedthrough)" for n in outputs}


@pytest.mark.parametrize("law", ["BCITSMC", "ITSMC", "SMCC", "PIDC"])
def test_controller_info_shows_the_design_interface_and_its_feedthrough(law):
    path = FMU_DIR / f"{law}.fmu"
    if not path.is_file():
        pytest.skip(f"{path.name} not built")
    text = info(path)
    rows = variable_rows(text)
    # the controller interface (README): inputs x [m], f [N], f_ref [N]; output u [V]
    for name, causality, unit in (("x", "input", "m"), ("f", "input", "N"), ("f_ref", "input", "N"),
                                  ("u", "output", "V")):
        assert (rows[name]["causality"], rows[name]["unit"]) == (causality, unit), name
    # u_k is computed from the inputs at t_k: a direct dependency on all three
    assert dependencies(text) == {"u": "x (dependent), f (dependent), f_ref (dependent)"}


def test_missing_file(tmp_path):
    with pytest.raises(FmuError, match=r"nope\.fmu: no such file$"):
        info(tmp_path / "nope.fmu")


def test_directory(tmp_path):
    with pytest.raises(FmuError, match="is a directory; give the .fmu file"):
        info(tmp_path)


def test_not_a_zip(tmp_path):
    bad = tmp_path / "text.fmu"
    bad.write_text("not an FMU\n")
    with pytest.raises(FmuError, match="text.fmu: not a zip archive"):
        info(bad)


def test_zip_without_model_description(tmp_path):
    bad = tmp_path / "empty.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("resources/readme.txt", "hello")
    with pytest.raises(FmuError, match="empty.fmu: no modelDescription.xml at the top of the archive"):
        info(bad)


def test_broken_model_description(tmp_path):
    bad = tmp_path / "broken.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    with pytest.raises(FmuError, match="broken.fmu: invalid modelDescription.xml: ") as exc:
        info(bad)
    assert "\n" not in str(exc.value)
