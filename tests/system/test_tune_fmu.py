"""Tuning a controller FMU from elsewhere with the same protocols as the registered laws (usmforce tune FILE.fmu
--tune NAME=LO:HI ... [--ports ...]): the objective of a law's FMU under other names equals the registered law's,
gain set for gain set, and a tuning run writes an .ssv of the searched parameters that the FMU co-simulation
confirms."""
from __future__ import annotations

import json

import pytest

from conftest import ROOT
from test_ports import RENAMED, renamed_fmu
from usmforce.errors import ScenarioError
from usmforce.ssp.read import read_ssv
from usmforce.tuning.objective import task_objective
from usmforce.tuning.space import fmu_space
from usmforce.tuning.tune import training_runs, tune

SPACE = ["K_P=2000:200000", "K_I=20000:2000000", "K_D=5:1500"]   # PIDC's bounds (usmforce.tuning.space.BOUNDS)


@pytest.mark.parametrize("objective", ["constrained", "robust"])
def test_a_laws_fmu_under_other_names_has_the_laws_objective(tmp_path, monkeypatch, objective):
    monkeypatch.chdir(ROOT)      # ./ssp/native: the checkout's native build
    fmu = fmu_space(renamed_fmu(tmp_path), SPACE)
    _, law_specs, _, _ = training_runs("PIDC", None, None, None, objective)
    _, fmu_specs, _, _ = training_runs(fmu, None, None, None, objective, ports=RENAMED)
    assert [c for c, _ in law_specs] == [c for c, _ in fmu_specs]
    n = 4 if objective == "robust" else len(law_specs)      # (the robust set's 14 runs: its first four)
    for gains in ({}, {"K_P": 3.0e4, "K_I": 2.0e5, "K_D": 120.0}):
        a = task_objective(None, "k", law_specs[:n], gains, objective)
        b = task_objective(None, "k", fmu_specs[:n], gains, objective)
        assert (a["objective"], a["cases"], a["failed"]) == (b["objective"], b["cases"], b["failed"]), gains


def test_tuning_a_controller_fmu_writes_its_searched_parameters_and_checks_them(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    r = tune(str(renamed_fmu(tmp_path)), "training/scurve_0.75Hz", 10, out=tmp_path / "out" / "Foreign.ssv",
             workers=1, echo=lambda *a: None, tune_params=SPACE[:2], ports=RENAMED)
    assert r.evaluations == 10 and r.best_objective <= r.start_objective
    assert set(read_ssv(r.ssv)) == {"K_P", "K_I"}
    summary = json.loads((tmp_path / "out" / "Foreign.tune.json").read_text())
    assert summary["fmu_check"]["equal"] and summary["bounds"]["K_P"] == {"lo": 2000.0, "hi": 200000.0, "scale": "log"}


def test_a_controller_fmus_search_space_is_checked(tmp_path):
    fmu = renamed_fmu(tmp_path)
    with pytest.raises(ScenarioError, match="no Real parameter 'K_Q'; did you mean 'K_P'"):
        fmu_space(fmu, ["K_Q"])
    with pytest.raises(ScenarioError, match="give its bounds as K_P=LO:HI"):
        fmu_space(fmu, ["K_P"])
    with pytest.raises(ScenarioError, match="need LO < HI"):
        fmu_space(fmu, ["K_P=5:1"])
    with pytest.raises(ScenarioError, match="name the parameters to tune"):
        fmu_space(fmu, [])
