"""The Python API raises the classes docs/errors.md and docs/api.md name, and the command line
exits with the code of that class, for one case of each documented row; and the first mistakes
of a new user say what to do next (issue 23, points 4 and 5)."""
from __future__ import annotations

import json

import pytest

import usmforce
from usmforce.cli import main
from usmforce.experiments.run import RunError
from usmforce.fmi.fmu import FmuError
from usmforce.ssp import SspError
from conftest import FMU_DIR, ROOT

ScenarioError = usmforce.ScenarioError

ROWS = [  # (docs/errors.md row, changes, class the API raises, exit code of the CLI, text of the message)
    ("ScenarioError: unknown FMU parameter", {"controller.k1": 1}, ScenarioError, 2,
     "override controller.k1: BCITSMC.fmu has no parameter 'k1'; did you mean 'k_1'? known: K_s0,"),
    ("ScenarioError: out-of-range run setting", {"step_size": 0.0007}, ScenarioError, 2,
     "key 'step_size': 0.0007 s does not divide stop_time = 1.0 s"),
    ("ScenarioError: unknown shape", {"reference.shape": "sine"}, ScenarioError, 2, "unknown shape 'sine'"),
    ("SspError: unknown controller variant", {"variant": "LQR"}, SspError, 2,
     "unknown controller variant 'LQR'; available: BCITSMC, FPI, ITSMC, PIDC, SMCC"),
    ("FmuError: FMU file missing", {"controller_fmu": "/nowhere/C.fmu"}, FmuError, 2,
     "controller FMU /nowhere/C.fmu: no such file"),
    ("FmuError: not the controller interface", {"controller_fmu": str(FMU_DIR / "USMPlant.fmu")}, FmuError, 2,
     "not a controller FMU with the usmforce interface"),
    ("FmuError: a value an FMU refuses at set-up", {"controller.rho": 1.5}, FmuError, 2,
     "setting rho = 1.5 failed; FMU says: controller: invalid parameter: rho = 1.5 is outside its admissible range"),
    ("ParameterError, reported as FmuError", {"plant.F_s": 0.01}, FmuError, 2,
     "F_s = 0.01 N must be >= F_c"),
    ("DivergenceError, reported as RunError", {"plant.f_range": 0.08, "stop_time": 0.3}, RunError, 3,
     "beyond the sensor range"),
]


def _cli_value(v) -> str:
    return json.dumps(v) if isinstance(v, str) else str(v)


@pytest.mark.parametrize("row,changes,cls,code,needle", ROWS, ids=[r[0] for r in ROWS])
def test_the_api_raises_the_documented_class_and_the_cli_exits_with_its_code(row, changes, cls, code, needle,
                                                                            tmp_path, capsys):
    changes = {"stop_time": 1.0, **changes}
    with pytest.raises(cls) as info:
        usmforce.simulate("paper/base", changes=changes)
    assert needle in str(info.value) and info.value.exit_code == code
    assert type(info.value) is cls or cls is RunError      # not a RunError wrapping an input error
    with pytest.raises(cls):                                # the same with out= (the run's folder written)
        usmforce.simulate("paper/base", changes=changes, out=tmp_path / "api")
    args = ["run", "paper/base", "--out", str(tmp_path / "cli")]
    for k, v in changes.items():
        args += ["--set", f"{k}={_cli_value(v)}"]
    assert main(args) == code
    assert needle in capsys.readouterr().err


def test_a_scenario_file_that_does_not_exist_is_a_scenario_error_with_close_matches(capsys):
    with pytest.raises(ScenarioError, match=r"paper/bse: no such file .*; did you mean 'paper/base'( or '[^']+')?\?"):
        usmforce.simulate("paper/bse")
    assert main(["run", "paper/bse"]) == 2


def test_before_build_the_messages_name_usmforce_build(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper/base", "--stop-time", "1"]) == 2
    assert "ssp: no such SSD folder or .ssp archive; run `usmforce build` first" in capsys.readouterr().err
    # a dry run checks what the batch would check first: the FMUs are not there
    assert main(["batch", "layers", "--dry-run", "--flavour", "python"]) == 2
    assert "run `usmforce build` first" in capsys.readouterr().err


def test_a_removed_fmu_suggests_rebuilding(tmp_path, monkeypatch, capsys):
    import shutil
    shutil.copytree(ROOT / "ssp", tmp_path / "ssp", ignore=shutil.ignore_patterns("native", "*.ssp"))
    (tmp_path / "ssp" / "resources" / "USMPlant.fmu").unlink()
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper/base", "--stop-time", "1"]) == 2
    err = capsys.readouterr().err
    assert "references 'resources/USMPlant.fmu', which does not exist" in err and "or rebuild if you removed it" in err


def test_one_name_form_for_sweeps_everywhere(capsys):
    outs = []
    for name in ("layers", "sweeps/layers", "scenarios/sweeps/layers.toml"):
        assert main(["batch", name, "--dry-run"]) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1] == outs[2] and "45 runs" in outs[0]


def test_ctrl_c_says_what_is_kept_and_how_to_resume(monkeypatch, capsys):
    import usmforce.batch.runner

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(usmforce.batch.runner, "run_batch", interrupted)
    assert main(["batch", "layers"]) == 130
    err = capsys.readouterr().err
    assert "usmforce batch: interrupted; finished runs are kept" in err and "the same command again resumes" in err


def test_a_variant_set_on_a_scenario_with_a_controller_fmu_is_refused(tmp_path):
    sc = tmp_path / "own.toml"
    sc.write_text(f'base = "paper/base"\ncontroller_fmu = "{FMU_DIR / "PIDC.fmu"}"\n')
    with pytest.raises(ScenarioError, match="variant = 'ITSMC' conflicts with the scenario's controller_fmu"):
        usmforce.prepare(str(sc), changes={"variant": "ITSMC"})
