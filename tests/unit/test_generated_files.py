"""Committed generated files are up to date with the variable tables (single source of truth)."""
from __future__ import annotations

from pathlib import Path

from usmforce.tools import docs
from conftest import SSP_DIR
from usmforce.ssp import write as ssp


def test_parameter_page_is_up_to_date():
    assert docs.PAGE.read_text() == docs.render(), "run `python -m usmforce.tools.docs`"


def test_committed_ssp_sources_are_up_to_date(tmp_path):
    written = ssp.write_sources(tmp_path)
    for path in written:
        committed = SSP_DIR / path.relative_to(tmp_path)
        assert committed.read_bytes() == path.read_bytes(), f"{committed} is stale: run `usmforce build`"
    assert {p.name for p in SSP_DIR.glob("*.ssd")} == {p.name for p in Path(tmp_path).glob("*.ssd")}
