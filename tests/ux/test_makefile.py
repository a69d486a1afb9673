"""The Makefile's commands name modules and commands that exist (`make run` is the README's first command)."""
from __future__ import annotations

import importlib.util
import re

from conftest import ROOT


def test_every_python_module_the_makefile_runs_exists():
    text = (ROOT / "Makefile").read_text()
    modules = re.findall(r"-m ([A-Za-z_][\w.]*)", text)
    assert "pytest" in modules
    missing = [m for m in modules if m not in ("venv", "pip", "pytest") and importlib.util.find_spec(m) is None]
    assert not missing, f"the Makefile runs modules that do not exist: {missing}"


def test_every_usmforce_command_the_makefile_runs_exists(capsys):
    import pytest
    from usmforce.cli import build_parser
    used = sorted(set(re.findall(r"/usmforce (\w[\w-]*)", (ROOT / "Makefile").read_text())))
    assert "suite" in used
    for command in used:  # `usmforce COMMAND --help` exits 0 for a command that exists, 2 otherwise
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args([command, "--help"])
        assert exit_.value.code == 0, command
