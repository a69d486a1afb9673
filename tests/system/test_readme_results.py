"""The result blocks of the README and docs/results.md are what `usmforce suite paper` (make run) computes now: the
suite is run (340 runs on the native FMUs, about a minute) and its table.md compared with both blocks, line for
line. The numbers are rounded to 0.01 mN or three digits, so this holds across the x86_64 Linux machines the
project is run on (the rows are bit for bit on one platform, libm and CPU class). A failure means the code
changed the results: `make run`, then `python -m usmforce.tools.readme_results`, and read what changed."""
from __future__ import annotations

import pytest

from conftest import ROOT
from usmforce.errors import UsmforceError
from usmforce.studies.suite import run_suite
from usmforce.tools import readme_results as rr

TABLE_MD = ("### Table I: x\n\n| a |\n\n### Table II: y\n\n| b |\n| c |\n\n### The paper's observations, measured\n\n"
            "3 of 11 hold. \"holds\": ...\n\n| o |\n")


def test_the_blocks_are_replaced_between_their_markers_only():
    text = f"# T\nbefore\n{rr.BEGIN}\nold\n{rr.END}\nafter\n"
    new = rr.with_block(text, "| a |\n")
    assert new == f"# T\nbefore\n{rr.BEGIN}\n| a |\n{rr.END}\nafter\n"
    assert rr.block(new) == "| a |\n"
    with pytest.raises(UsmforceError, match="no results block"):
        rr.block("# no markers\n")


def test_the_readme_quotes_table_ii_and_the_observations_count_the_results_page_everything():
    parts = rr.page_parts(TABLE_MD)
    assert parts[rr.README] == ("### Table II: y\n\n| b |\n| c |\n\n**The paper's observations:** 3 of 11 hold. "
                                "\"holds\": ... (docs/results.md lists them)\n")
    assert parts[rr.RESULTS_PAGE] == TABLE_MD
    with pytest.raises(UsmforceError, match="one section titled 'Table II:"):
        rr.readme_part(TABLE_MD.replace("Table II", "Table 2"))


@pytest.mark.long
def test_the_pages_results_are_the_paper_suites(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)      # the checkout's native build
    out = run_suite("paper", tmp_path, echo=lambda *a: None, show=lambda *a: None, workers=2, flavour="native")
    for page, generated in rr.page_parts((out / "table.md").read_text()).items():
        quoted = rr.block(page.read_text(), page)
        assert quoted.splitlines() == generated.splitlines(), \
            f"{page.name}'s results block is not what `usmforce suite paper` computes: make run, then " \
            "python -m usmforce.tools.readme_results"
