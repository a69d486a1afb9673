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
    """The native generator's C lives in template files (usmforce/builder/templates/); `fill` refuses a hole left
    empty or a value without its hole, and every generated <MODEL>_model.c has no hole left."""
    import pytest
    from usmforce.builder import native_sources as ns
    assert ns.fill("a @X@ b", {"X": "1"}) == "a 1 b"
    with pytest.raises(ValueError, match="holes"):
        ns.fill("a @X@ @Y@", {"X": "1"})
    with pytest.raises(ValueError, match="holes"):
        ns.fill("a @X@", {"X": "1", "Z": "2"})
    for spec in ns.specs():
        text = ns.model_source(spec, "{00000000-0000-0000-0000-000000000000}")
        assert "@" not in text and f'"{spec.model}"' in text, spec.model


def test_the_c_check_of_a_law_is_written_from_its_validator_and_refused_without_one():
    """<L>_check is each cross check of the law's validator(...) by its C twin, in order; a hand-written validate,
    or a check naming no C twin, is refused with the law's name (not compiled into a C check that checks less)."""
    import pytest
    from usmforce.controllers.common import check_adaptive_bounds, check_common, validator
    from usmforce.errors import UsmforceError
    from usmforce.builder.native_sources import law_check
    c = law_check("L", validator((), check_common, check_adaptive_bounds))
    assert c.splitlines()[2:4] == ["    if (usm_check_common(p->c_i, p->m_i, msg, n)) return 1;",
                                   "    if (usm_check_adaptive_bounds(p->K_s_min, p->K_s_max, p->K_s0, msg, n)) return 1;"]
    with pytest.raises(UsmforceError, match="L: validate is not declared by"):
        law_check("L", lambda values: values)

    def check_own(p):
        pass
    with pytest.raises(UsmforceError, match="L: the cross check check_own names no C twin"):
        law_check("L", validator((), check_common, check_own))


def test_build_refuses_an_unknown_model_and_names_the_known_ones(tmp_path, capsys):
    from usmforce.cli import main
    assert main(["build", "--only", "BCITSMc", "--dest", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--only: no model 'BCITSMc'; did you mean 'BCITSMC'" in err and "USMPlant" in err
    assert not any(tmp_path.iterdir())


def test_the_slaves_declarations_read_from_source_are_the_slave_classes():
    """The native build reads what a slave declares (description, author, licence, FEEDTHROUGH,
    INITIAL_FROM_PARAMETERS) from the FMU side's source, without importing pythonfmu
    (usmforce.builder.description.slave_declarations): the same values as the classes themselves."""
    import importlib
    from usmforce.builder.native_sources import specs
    for spec in specs(include_missing=True):
        package = "plant" if spec.model in ("USMPlant", "ForceReference") else "controllers"
        cls = getattr(importlib.import_module(f"usmforce.{package}.slaves"), spec.model)
        d = spec.declaration
        assert (d.description, d.author, d.license, d.feedthrough, d.initial_from_parameters) == \
            (cls.DESCRIPTION, cls.author, cls.license, cls.FEEDTHROUGH, cls.INITIAL_FROM_PARAMETERS), spec.model
