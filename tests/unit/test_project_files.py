"""The project's citation and licence files say what pyproject.toml says (version, licence)."""
from __future__ import annotations

import re
import tomllib

from conftest import ROOT


def test_citation_and_licence_agree_with_pyproject():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(r'^version: "([^"]+)"$', cff, re.M).group(1) == meta["version"]
    assert re.search(r"^license: (\S+)$", cff, re.M).group(1) == meta["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
