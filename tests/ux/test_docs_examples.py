"""The sweep example of docs/batch.md, taken from the page itself, is a valid sweep: it loads, expands and
passes the check a batch makes before it runs (every parameter name and value type accepted by the FMUs).
The page once gave random float seeds that every run then refused."""
from __future__ import annotations

from conftest import ROOT, SCENARIO_DIR
from usmforce.batch.sweep import load_sweep, precheck


def test_the_batch_page_sweep_example_is_a_valid_sweep(tmp_path):
    text = (ROOT / "docs" / "batch.md").read_text()
    block = text.split("```toml", 1)[1].split("```", 1)[0]
    block = block.replace('base = "../paper/base.toml"', f'base = "{SCENARIO_DIR}/paper/base.toml"')
    block = block.replace('"../tuned/', f'"{SCENARIO_DIR}/tuned/')
    (tmp_path / "example.toml").write_text(block)
    sweep = load_sweep(str(tmp_path / "example.toml"))
    assert len(sweep.runs) == 4 * 3 * 7 * 5 * 5 * 2 * 2
    assert all(type(r.params["plant.seed"]) is int for r in sweep.runs)
    precheck(sweep)


def test_the_numbers_marked_in_the_docs_are_what_the_master_computes_now():
    """docs/other-tools.md quotes BCITSMC's Table II error (0.5 Hz, 10 s, measured force over 2-10 s) in three
    master settings; each quoted value, marked `<!-- docs-number: KEY -->`, must be the value the master gives
    today to the printed digits (before, the page kept numbers of an earlier plant: 1.22 / 1.16 mN)."""
    import re
    import usmforce
    text = (ROOT / "docs" / "other-tools.md").read_text()
    quoted = dict(re.findall(r"<!-- docs-number: ([\w-]+) -->([0-9.]+) mN", text))
    settings = {"gauss-seidel": ("gauss-seidel", False), "jacobi": ("jacobi", False),
                "jacobi_zero_start": ("jacobi", True)}
    assert set(quoted) == set(settings), quoted
    for key, (mode, zero) in settings.items():
        r = usmforce.simulate("paper/base", changes={"zero_start": zero}, mode=mode, flavour="native")
        digits = len(quoted[key].split(".")[1])
        assert f"{r.metrics['measured']['e_rms'] * 1e3:.{digits}f}" == quoted[key], (key, r.metrics["measured"])
