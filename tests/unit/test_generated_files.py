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


def test_the_c_templates_fill_every_hole_and_nothing_else():
    """The native generator's C lives in template files (usmforce/tools/templates/); `fill` refuses a hole left
    empty or a value without its hole, and every generated <MODEL>_model.c has no hole left."""
    import pytest
    from usmforce.tools import native_sources as ns
    assert ns.fill("a @X@ b", {"X": "1"}) == "a 1 b"
    with pytest.raises(ValueError, match="holes"):
        ns.fill("a @X@ @Y@", {"X": "1"})
    with pytest.raises(ValueError, match="holes"):
        ns.fill("a @X@", {"X": "1", "Z": "2"})
    for spec in ns.specs():
        text = ns.model_source(spec, "{00000000-0000-0000-0000-000000000000}")
        assert "@" not in text and f'"{spec.model}"' in text, spec.model
