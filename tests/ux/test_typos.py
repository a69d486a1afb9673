"""Typos are reported all at once, each with its likely meaning: the unknown keys of a scenario file, and the
overrides that name parameters an FMU does not have (k_l -> k_1: a slip of l for 1 comes before difflib's
nearest names, which for k_l are k_f, k_i, k_n)."""
from __future__ import annotations

import pytest

import usmforce
from conftest import SCENARIO_DIR
from usmforce.cli import main
from usmforce.errors import ScenarioError, near_names


def test_every_unknown_key_of_a_scenario_file_is_named_with_its_suggestion(tmp_path, capsys):
    sc = tmp_path / "typos.toml"
    sc.write_text(f'base = "{SCENARIO_DIR / "paper" / "base.toml"}"\nstop_tme = 3.0\n[controler]\nk_1 = 0.1\n')
    assert main(["run", str(sc)]) == 2
    err = capsys.readouterr().err
    assert "unknown keys 'controler' (did you mean 'controller' or 'controller_fmu'?), 'stop_tme' (did you mean 'stop_time'?)" in err


def test_every_unknown_override_is_named_across_the_components():
    with pytest.raises(ScenarioError) as exc:
        usmforce.simulate("paper/base", changes={"controller.k_l": 0.1, "controller.gama": 2.0, "plant.F_cc": 0.1},
                          stop_time=0.01)
    text = str(exc.value)
    assert "controller (BCITSMC.fmu): 'k_l' (did you mean 'k_1'" in text
    assert "'gama' (did you mean 'gamma'?)" in text and "plant (USMPlant.fmu): 'F_cc' (did you mean 'F_c'" in text


def test_a_slip_of_the_keyboard_comes_first():
    assert near_names("k_l", ["k_n", "k_i", "k_f", "k_1", "k_2"])[0] == "k_1"
    assert near_names("K_SO", ["K_s0", "K_s_max"])[0] == "K_s0"
    assert near_names("stop-time", ["stop_time", "step_size"]) == ["stop_time"]
    assert near_names("zzz", ["k_1"]) == []
