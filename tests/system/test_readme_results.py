"""The README's results block is what `usmforce suite paper` (make run) computes now: the suite is run (290 runs on
the native FMUs, about a minute) and its table.md compared with the block, line for line. The numbers are
rounded to 0.01 mN or three digits, so this holds across the x86_64 Linux machines the project is run on (the
rows are bit for bit on one platform, libm and CPU class). A failure means the code changed the results: run
`make run`, then `python -m usmforce.tools.readme_results`, and read what changed before committing it."""
from __future__ import annotations

import pytest

from conftest import ROOT
from usmforce.studies.suite import run_suite
from usmforce.tools import readme_results


def test_the_block_is_replaced_between_its_markers_only():
    text = f"# T\nbefore\n{readme_results.BEGIN}\nold\n{readme_results.END}\nafter\n"
    new = readme_results.with_block(text, "| a |\n")
    assert new == f"# T\nbefore\n{readme_results.BEGIN}\n| a |\n{readme_results.END}\nafter\n"
    assert readme_results.block(new) == "| a |\n"
    with pytest.raises(Exception, match="no results block"):
        readme_results.block("# no markers\n")


@pytest.mark.long
def test_the_readmes_results_are_the_paper_suites(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)      # the checkout's native build
    out = run_suite("paper", tmp_path, echo=lambda *a: None, show=lambda *a: None, workers=2, flavour="native")
    generated = (out / "table.md").read_text()
    quoted = readme_results.block((ROOT / "README.md").read_text())
    assert quoted.splitlines() == generated.splitlines(), \
        "README.md's results block is not what `usmforce suite paper` computes: make run, then " \
        "python -m usmforce.tools.readme_results"
