"""Committed generated files are up to date with the variable tables (single source of truth)."""
from __future__ import annotations

from pathlib import Path

from usmforce.tools import docs
from conftest import SSP_DIR
from usmforce.ssp import write as ssp


def test_parameter_page_is_up_to_date():
    assert docs.PAGE.read_text() == docs.render(), "run `python -m usmforce.tools.docs`"


def test_scenario_page_lists_every_key_the_checker_accepts_and_is_up_to_date(tmp_path):
    """docs/scenarios.md is written from KEY_DOCS and lists every key; a key not in it is refused, with the
    allowed keys named (the checker's list and the page's are the same list)."""
    from usmforce.experiments.scenario import KEY_DOCS, ScenarioError, load
    assert docs.SCENARIO_PAGE.read_text() == docs.render_scenarios(), "run `python -m usmforce.tools.docs`"
    page = docs.SCENARIO_PAGE.read_text()
    for key in KEY_DOCS:
        assert f"| `{key}` |" in page
    bad = tmp_path / "bad.toml"
    bad.write_text('stop_tiem = 1.0\n')
    try:
        load(bad)
    except ScenarioError as exc:
        assert "unknown key 'stop_tiem'" in str(exc) and all(k in str(exc) for k in ("stop_time", "metrics_window"))
    else:
        raise AssertionError("an unknown key was accepted")


def test_committed_ssp_sources_are_up_to_date(tmp_path):
    written = ssp.write_sources(tmp_path)
    for path in written:
        committed = SSP_DIR / path.relative_to(tmp_path)
        assert committed.read_bytes() == path.read_bytes(), f"{committed} is stale: run `usmforce build`"
    assert {p.name for p in SSP_DIR.glob("*.ssd")} == {p.name for p in Path(tmp_path).glob("*.ssd")}
