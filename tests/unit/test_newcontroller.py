"""`usmforce new-controller`: the files it writes (the law, its C core, its test), the names and files it
refuses."""
from __future__ import annotations

import pytest

from usmforce.tools.newcontroller import TemplateError, new_controller, new_standalone


@pytest.mark.parametrize("name", ["USMPlant", "ForceReference", "SystemStructure", "Usmplant"])
def test_reserved_names_are_refused_before_anything_is_written(tmp_path, name):
    (tmp_path / "controller_fmu").mkdir()
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    with pytest.raises(TemplateError, match="is taken"):
        new_controller(name, root=tmp_path)
    assert not any(tmp_path.rglob("*.py"))


def test_a_free_name_writes_the_law_its_c_core_and_its_test(tmp_path):
    (tmp_path / "controller_fmu").mkdir()
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    law, c_source, c_header, test = new_controller("MYPI", root=tmp_path)
    assert law == tmp_path / "controller_fmu" / "mypi.py" and 'NAME = "MYPI"' in law.read_text()
    assert c_source == tmp_path / "controller_fmu" / "c" / "mypi.c" and c_header == c_source.with_suffix(".h")
    assert "int MYPI_step(MYPI_State *s, const MYPI_Params *p" in c_source.read_text()
    assert '#include "MYPI_params.h"' in c_header.read_text() and "USM_LAW_API(MYPI)" in c_header.read_text()
    assert "@" not in c_source.read_text() + c_header.read_text()   # every template hole filled
    assert test == tmp_path / "tests" / "unit" / "test_law_mypi.py" and test.is_file()
    # the C core compiles and equals the Python law: tests/native/test_new_law.py


def test_an_existing_c_core_is_not_overwritten_and_nothing_is_written(tmp_path):
    (tmp_path / "controller_fmu" / "c").mkdir(parents=True)
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    (tmp_path / "controller_fmu" / "c" / "mypi.h").write_text("mine")
    with pytest.raises(TemplateError, match="exists already"):
        new_controller("MYPI", root=tmp_path)
    assert not any(tmp_path.rglob("*.py")) and not (tmp_path / "controller_fmu" / "c" / "mypi.c").exists()
    assert (tmp_path / "controller_fmu" / "c" / "mypi.h").read_text() == "mine"


def test_standalone_writes_a_plain_pythonfmu_controller_and_its_test_and_overwrites_nothing(tmp_path):
    src, test = new_standalone("MYPI", tmp_path)
    assert (src, test) == (tmp_path / "mypi.py", tmp_path / "test_mypi.py")
    code = src.read_text()
    assert "class MYPI(Fmi2Slave)" in code and "usmforce" not in code.split('"""', 2)[2]  # no usmforce import
    compile(code, str(src), "exec")
    assert '"mypi.py"' in test.read_text() and "MYPI.fmu" in test.read_text()
    src.write_text("mine")
    with pytest.raises(TemplateError, match="exists already"):
        new_standalone("MYPI", tmp_path)
    assert src.read_text() == "mine"


def test_the_command_line_writes_the_standalone_project_outside_a_checkout(tmp_path, monkeypatch, capsys):
    from usmforce import cli, paths
    monkeypatch.setattr(paths, "CHECKOUT", None)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["new-controller", "MYPI"]) == 0
    assert (tmp_path / "mypi.py").is_file() and (tmp_path / "test_mypi.py").is_file()
    assert "python -m pythonfmu build -f mypi.py" in capsys.readouterr().out
