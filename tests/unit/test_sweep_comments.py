"""The run counts the sweep files' comments state are the counts they produce."""
from __future__ import annotations

import re

import pytest

from usmforce.batch.sweep import load_sweep
from conftest import SCENARIO_DIR

SWEEPS = sorted((SCENARIO_DIR / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_stated_run_counts_are_true(path):
    comments = " ".join(line for line in path.read_text().splitlines() if line.startswith("#"))
    stated = [int(n) for n in re.findall(r"\b(\d+) runs\b", comments)]
    if stated:
        assert stated == [len(load_sweep(path).runs)] * len(stated)
