"""Values that look like a unit slip are named before the run (and the run goes on), and a long run is never
silent: past a few seconds it shows an ETA, on a terminal and, as whole lines, in a log."""
from __future__ import annotations

import logging
import re
import subprocess
import sys

import pytest

from conftest import ROOT
from usmforce import progress

CLI = [sys.executable, "-m", "usmforce.cli"]


@pytest.mark.parametrize("setting, needle", [
    ("plant.tau_u=0.6", "warning: plant.tau_u = 0.6 s is 1,000 times the value it replaces (0.0006 s): a factor near "
                        "1000: a unit slip"),
    ("controller.k_1=0.0001", r"warning: controller.k_1 = 0.0001 s is 1/\d+ of the value it replaces \([\d.]+ s\): "
                              r"check the value and its unit"),
    ("step_size=0.5", "warning: step_size = 0.5 s is 500 times the value it replaces (0.001 s): a factor near 1000"),
])
def test_a_likely_unit_slip_is_named_before_the_run(tmp_path, setting, needle):
    r = subprocess.run(CLI + ["run", "paper/base", "--stop-time", "1", "--set", setting, "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    first = r.stderr.splitlines()[0] if r.stderr else ""
    assert re.search(needle if needle.startswith("warning: controller") else re.escape(needle), first), r.stderr


def test_a_value_near_the_one_it_replaces_is_not_named(tmp_path):
    r = subprocess.run(CLI + ["run", "paper/base", "--stop-time", "0.5", "--set", "plant.tau_u=0.003",
                              "--set", "controller.k_1=0.5", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr


def test_a_long_run_logs_its_progress_and_eta_off_a_terminal(monkeypatch, caplog):
    clock = iter([0.0, 1.0, 2.0, 4.0, 5.0, 15.0, 16.0])   # perf_counter at creation, then at each call
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    monkeypatch.setattr(progress.Reporter, "drawing", staticmethod(lambda: False))
    cb = progress.Reporter().callback("base")
    with caplog.at_level(logging.INFO, logger="usmforce"):
        for k in (10, 20, 40, 50, 75, 80):
            cb(k, 100)
    lines = [r.getMessage() for r in caplog.records]
    # silent for the first LONG_RUN_S, then one line, the next LINE_EVERY_S later: ETA = elapsed (n - k) / k
    assert lines == ["  base: 40 % after 4 s, ETA 6 s", "  base: 75 % after 15 s, ETA 5 s"], lines
