"""Every run carries the verdict the robustness suite gives (usmforce.experiments.verdicts) and
warns about inputs beyond the plant's ranges: `run` (stdout, stderr, metrics.json, exit code),
the API, batches."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

import usmforce
from usmforce.experiments import verdicts
from conftest import ROOT

CLI = [sys.executable, "-m", "usmforce.cli"]


def test_a_limit_cycle_run_is_flagged_with_exit_1(tmp_path):
    """SMCC in Jacobi order with a twice stronger motor rides the +/-10 V limit (docs/robustness.md, b_x2): `run`
    says so on stdout and stderr, writes it into metrics.json and exits 1; the saturation it quotes is the one
    computed here from the time series."""
    p = subprocess.run(CLI + ["run", "paper/base", "--set", "variant=SMCC", "--mode", "jacobi", "--set", "plant.b=0.4",
                              "--set", "flavour=native", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 1, p.stderr
    m = json.loads((tmp_path / "base" / "metrics.json").read_text())
    # independent of the verdict code: the command sits at the 10 V limit most of the last 2 s
    data = np.loadtxt(tmp_path / "base" / "timeseries.csv", delimiter=",", skiprows=1)
    names = [n.strip('"') for n in (tmp_path / "base" / "timeseries.csv").read_text().splitlines()[0].split(",")]
    t, u = data[:, 0], data[:, names.index("controller.u")]
    at_limit = np.abs(u) >= 10.0 - 1e-9
    tail = np.mean(at_limit[t >= 8.0 - 1e-9])
    window = np.mean(at_limit[(t >= 2.0 - 1e-9) & (t <= 10.0 + 1e-9)])
    assert tail > 0.5
    assert m["verdict"] == "limit cycle" and "of the last 2 s" in m["verdict_reason"]
    assert p.stdout.startswith("base: limit cycle, e_rms ")
    assert f"warning: base: verdict limit cycle (u at the +/-10 V limit in {tail:.0%} of the last 2 s" in p.stderr
    assert f"actuator limit in {window:.0%} of the metrics window" in p.stderr and "exit 1" in p.stderr


def test_inputs_beyond_the_plant_s_ranges_are_warned_about():
    r = usmforce.simulate("paper/base", changes={"reference.amplitude": 100, "reference.frequency": 500}, stop_time=0.5,
                          metrics_window=(0.1, 0.5))
    text = " | ".join(r.warnings)
    assert "the force reference reaches 100 N, beyond the sensor range f_range = 14.7 N" in text
    assert "reference.frequency = 500 Hz is sampled 2 times per period at step_size = 0.001 s (Nyquist: 500 Hz" in text
    assert r.verdict == r.metrics["verdict"] != "stable"


def test_a_nominal_run_is_stable_and_warns_about_nothing():
    r = usmforce.simulate("paper/base", stop_time=3)
    assert r.verdict == "stable" and r.warnings == [] and r.metrics["verdict_reason"] == ""


def test_the_run_verdict_is_the_robustness_suite_s_without_a_nominal_reference():
    m = {"limits": {"f_true_peak": 0.2, "sat_fraction_tail": 0.5, "sat_fraction": 0.5, "u_limit": 10.0,
                    "tail_s": 2.0}, "true": {"e_rms": 1.0}}
    assert verdicts.judge(dict(m))["verdict"] == verdicts.verdict(m, None, None) == "limit cycle"
    m["limits"]["sat_fraction_tail"] = 0.0
    assert verdicts.judge(dict(m))["verdict"] == "stable"   # no nominal: a large e_rms alone is not "degraded"
    assert verdicts.verdict(m, None, 1e-3) == "degraded"


def test_a_second_run_into_the_same_folder_says_that_it_replaced_the_first(tmp_path):
    args = CLI + ["run", "paper/base", "--stop-time", "1", "--out", str(tmp_path)]
    first = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert first.returncode == 0 and "replaced" not in first.stderr
    second = subprocess.run(args + ["--set", "controller.k_1=0.2"], capture_output=True, text=True, cwd=ROOT,
                            timeout=120)
    assert second.returncode == 0
    assert f"note: {tmp_path / 'base'} held an earlier result of 'base'; replaced it" in second.stderr
    prov = json.loads((tmp_path / "base" / "provenance.json").read_text())
    assert prov["components"]["controller"]["parameters"]["k_1"] == 0.2
