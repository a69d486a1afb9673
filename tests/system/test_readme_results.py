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


def test_the_readme_verdicts_numbers_are_its_tables_and_the_papers():
    """The three-line verdict under the block quotes the baselines' magnitudes: the paper's PIDC and SMCC errors
    (usmforce.experiments.paper) and the measured ones of the block's Gauss-Seidel columns, rounded as written."""
    import re
    from usmforce.experiments import paper
    text = (ROOT / "README.md").read_text()
    block = rr.block(text)
    paper_mn = [v * 1e3 for law in ("PIDC", "SMCC") for v in paper.TABLE2[law]["e_rms"]]
    measured = []
    for law in ("PIDC", "SMCC"):
        row = next(line for line in block.splitlines() if line.startswith(f"| {law} |"))
        gs = row.split(" | ")[1]                                   # e_rms GS 0.25 / 0.5 / 1 Hz, mean±sd
        measured += [float(m) for m in re.findall(r"([\d.]+)±", gs)]
    assert len(measured) == 6
    quote = f"the paper's PIDC and SMCC err by {min(paper_mn):.0f}-{max(paper_mn):.0f} mN, here " \
            f"{min(measured):.1f}-{max(measured):.1f} mN"
    assert quote in " ".join(text.split()), quote
