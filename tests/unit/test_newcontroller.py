"""`usmforce new-controller` refuses names whose FMU or SSD would overwrite the project's own."""
from __future__ import annotations

import pytest

from usmforce.tools.newcontroller import TemplateError, new_controller


@pytest.mark.parametrize("name", ["USMPlant", "ForceReference", "SystemStructure", "Usmplant"])
def test_reserved_names_are_refused_before_anything_is_written(tmp_path, name):
    (tmp_path / "controller_fmu").mkdir()
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    with pytest.raises(TemplateError, match="is taken"):
        new_controller(name, root=tmp_path)
    assert not any(tmp_path.rglob("*.py"))


def test_a_free_name_writes_the_law_and_its_test(tmp_path):
    (tmp_path / "controller_fmu").mkdir()
    (tmp_path / "tests" / "unit").mkdir(parents=True)
    law, test = new_controller("MYPI", root=tmp_path)
    assert law == tmp_path / "controller_fmu" / "mypi.py" and 'NAME = "MYPI"' in law.read_text()
    assert test == tmp_path / "tests" / "unit" / "test_law_mypi.py" and test.is_file()
