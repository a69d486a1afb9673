"""`usmforce validate` (usmforce.fmi.tools.validate_all) checks both flavours the build makes:
fmus/*.fmu (pythonfmu) and fmus/native/*.fmu (C) with their FMI 3.0 twins fmus/fmi3/*.fmu, each with
fmpy's validation; a missing native folder is a note, not an error (issue 15)."""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from conftest import FMU_DIR
from usmforce.fmi.fmu import FmuError
from usmforce.fmi.tools import validate_all

NATIVE_DIR = FMU_DIR / "native"


@pytest.fixture(scope="module")
def both_built():
    python = sorted(p.name for p in FMU_DIR.glob("*.fmu"))
    native = sorted(p.name for p in NATIVE_DIR.glob("*.fmu"))
    if not python or not native:
        pytest.fail(f"{FMU_DIR}: run `usmforce build` (both flavours; make test does)")
    assert python == native      # every model in both flavours
    return python


def _workspace(tmp_path, monkeypatch, python=(), native=()):
    """A workspace (the current folder) whose fmus/ holds copies of the given FMUs."""
    (tmp_path / "fmus").mkdir()
    for name in python:
        shutil.copy(FMU_DIR / name, tmp_path / "fmus" / name)
    if native:
        (tmp_path / "fmus" / "native").mkdir()
        for name in native:
            shutil.copy(NATIVE_DIR / name, tmp_path / "fmus" / "native" / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path / "fmus"


def test_the_built_fmus_of_both_flavours_validate(both_built, monkeypatch, capsys):
    monkeypatch.chdir(FMU_DIR.parent)
    assert validate_all() == 0
    lines = capsys.readouterr().out.splitlines()
    fmi3 = sorted(p.name for p in (FMU_DIR / "fmi3").glob("*.fmu"))
    assert fmi3 == both_built    # the FMI 3.0 FMUs of the native models
    assert lines == [f"{n}: OK" for n in both_built] + [f"native/{n}: OK" for n in both_built] + \
        [f"fmi3/{n}: OK" for n in fmi3]
    for n in both_built:    # what fmpy's own validator says of each file, independently
        assert validate_fmu(str(FMU_DIR / n)) == [] and validate_fmu(str(NATIVE_DIR / n)) == []
        assert validate_fmu(str(FMU_DIR / "fmi3" / n)) == []


def test_a_problem_in_a_native_fmu_is_reported_and_fails(both_built, tmp_path, monkeypatch, capsys):
    fmus = _workspace(tmp_path, monkeypatch, python=["USMPlant.fmu"], native=["ForceReference.fmu"])
    bad = fmus / "native" / "USMPlant.fmu"
    with zipfile.ZipFile(NATIVE_DIR / "USMPlant.fmu") as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":   # two variables named x
                data = data.replace(b'name="x_true"', b'name="x"', 1)
            zout.writestr(info, data)
    expected = validate_fmu(str(bad))
    assert len(expected) == 1 and 'The variable name "x"' in expected[0]
    assert validate_all() == 1
    assert capsys.readouterr().out.splitlines() == [
        "USMPlant.fmu: OK", "native/ForceReference.fmu: OK", "native/USMPlant.fmu: 1 problem(s)", f"  - {expected[0]}"]


def test_no_native_folder_is_a_note(both_built, tmp_path, monkeypatch, capsys):
    fmus = _workspace(tmp_path, monkeypatch, python=["ForceReference.fmu"])
    assert validate_all() == 0
    assert capsys.readouterr().out.splitlines() == [
        f"note: no native FMUs in {fmus / 'native'} (`usmforce build` makes them with a C compiler); "
        "validating the pythonfmu flavour only", "ForceReference.fmu: OK"]


def test_no_fmus_at_all_and_missing_files_keep_their_errors(tmp_path, monkeypatch):
    fmus = _workspace(tmp_path, monkeypatch)
    with pytest.raises(FmuError, match=f"^no FMUs found in {fmus}; run `usmforce build` first$"):
        validate_all()
    with pytest.raises(FmuError, match="^no such FMU file: nowhere/X.fmu$"):
        validate_all([Path("nowhere/X.fmu")])


def test_files_given_are_validated_alone(both_built, monkeypatch, capsys):
    monkeypatch.chdir(FMU_DIR.parent)
    assert validate_all([NATIVE_DIR / "PIDC.fmu", FMU_DIR / "PIDC.fmu"]) == 0
    assert capsys.readouterr().out.splitlines() == ["native/PIDC.fmu: OK", "PIDC.fmu: OK"]
