"""The run counts the sweep files' comments state are the counts they produce: every sweep file states one
("N runs"), and it is the number of runs load_sweep makes of it."""
from __future__ import annotations

import re

import pytest

from usmforce.batch.sweep import load_sweep
from conftest import SCENARIO_DIR

SWEEPS = sorted((SCENARIO_DIR / "sweeps").glob("*.toml"))


def run_count_problem(path) -> str | None:
    """What is wrong with the run count `path`'s comments state, or None."""
    comments = " ".join(line for line in path.read_text().splitlines() if line.startswith("#"))
    stated = [int(n) for n in re.findall(r"\b(\d+) runs\b", comments)]
    if not stated:
        return f"{path.name}: its comments state no run count ('N runs')"
    runs = len(load_sweep(path).runs)
    if stated != [runs] * len(stated):
        return f"{path.name}: its comments state {stated} runs, it makes {runs}"
    return None


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_stated_run_counts_are_true(path):
    assert run_count_problem(path) is None, run_count_problem(path)


def test_a_wrong_or_a_missing_count_is_found(tmp_path):
    """The broken inputs: layers.toml (45 runs) stating 44, and stating none."""
    text = (SCENARIO_DIR / "sweeps" / "layers.toml").read_text()
    text = text.replace('base = "../paper/base.toml"', f'base = "{SCENARIO_DIR / "paper" / "base.toml"}"')
    assert "45 runs" in text
    wrong, none = tmp_path / "wrong.toml", tmp_path / "none.toml"
    wrong.write_text(text.replace("45 runs", "44 runs"))
    none.write_text(text.replace("45 runs", "many runs"))
    assert run_count_problem(wrong) == "wrong.toml: its comments state [44] runs, it makes 45"
    assert run_count_problem(none) == "none.toml: its comments state no run count ('N runs')"
