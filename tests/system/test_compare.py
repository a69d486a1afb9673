"""`usmforce compare` (usmforce.studies.compare): controllers through Table II's scenarios beside the paper's numbers.
A controller FMU from elsewhere that is a registered law's FMU under another name must give that law's numbers
exactly (the same binary, the same default parameters); the table carries the paper's values for the laws only."""
from __future__ import annotations

import json
import shutil

import pytest

from conftest import ROOT, native_fmu_path
from usmforce.cli import main
from usmforce.errors import ScenarioError
from usmforce.experiments import paper
from usmforce.studies.compare import MODES, cells, controllers_of
from usmforce.studies.suite import load_suite


@pytest.mark.long
def test_a_laws_fmu_under_another_name_compares_equal_to_the_law(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)      # the checkout's native build
    mine = tmp_path / "MyPID.fmu"
    shutil.copy(native_fmu_path("PIDC"), mine)
    out = tmp_path / "res"
    assert main(["compare", "PIDC", str(mine), "--gains", "defaults", "--workers", "2", "--out", str(out)]) == 0
    d = out / "compare"
    summary = json.loads((d / "summary.json").read_text())
    assert len(summary) == 2 * len(paper.FREQUENCIES) * len(MODES) * 5 and all(e["error"] is None for e in summary)
    found = cells(summary, controllers_of(["PIDC", str(mine)], "defaults"))
    for mode in MODES:
        for f in paper.FREQUENCIES:
            assert len(found[("PIDC", mode, f)]) == 5
            assert found[("MyPID", mode, f)] == found[("PIDC", mode, f)]
    table = (d / "table.md").read_text()
    rows = {}
    for line in table.splitlines():   # the first table's rows (the composition table below repeats the labels)
        if line.startswith("| "):
            rows.setdefault(line.split(" | ")[0].strip("| "), line)
    assert "| 6.3 / 7.1 / 10.8 |" in rows["PIDC"] and " | - | " in rows["MyPID"]
    assert (d / "compare.png").stat().st_size > 10_000
    # the suite it ran is kept and reads back as a suite
    (_, table_name, runs), = load_suite(str(d / "compare.toml"))
    assert table_name == "table2" and len(runs) == 2 * len(paper.FREQUENCIES) * len(MODES) * 5
    assert "results in" in capsys.readouterr().out


def test_the_controllers_of_a_comparison_are_checked_before_anything_runs(tmp_path):
    a, b = tmp_path / "a" / "X.fmu", tmp_path / "b" / "X.fmu"
    for p in (a, b):
        p.parent.mkdir()
        shutil.copy(native_fmu_path("PIDC"), p)
    with pytest.raises(ScenarioError, match="two controllers named 'X'"):
        controllers_of([str(a), str(b)])
    with pytest.raises(ScenarioError, match="--gains 'robust'"):
        controllers_of(["PIDC"], "robust")
    with pytest.raises(ScenarioError, match="name the controllers"):
        controllers_of([])
    label, overlay = controllers_of(["BCITSMC"])[0]
    assert label == "BCITSMC" and overlay["parameter_sets"]["controller"][0].endswith("tuned/paper/BCITSMC.ssv")


@pytest.mark.parametrize("fmi", ["native", "fmi3"])
def test_a_controller_under_a_tools_port_names_joins_a_comparison_with_ports(tmp_path, monkeypatch, capsys, fmi):
    """--ports maps an FMU's own names (In1, In2, In3 -> Out1): the renamed PIDC binary, FMI 2.0 or FMI 3.0,
    compares equal to PIDC. (Units are converted as in a run: tests/system/test_ports.py; one seed here.)"""
    import usmforce.studies.compare as compare
    from conftest import FMU_DIR
    from test_ports import RENAMED, renamed_fmu
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(compare, "SEEDS", (0,))
    foreign = renamed_fmu(tmp_path, source=FMU_DIR / fmi / "PIDC.fmu")
    out = tmp_path / "res"
    args = ["compare", "PIDC", str(foreign), "--gains", "defaults", "--out", str(out), "--workers", "2", "--ports"]
    assert main(args + [f"{k}={v}" for k, v in RENAMED.items()]) == 0
    summary = json.loads((out / "compare" / "summary.json").read_text())
    found = cells(summary, controllers_of(["PIDC", str(foreign)], "defaults"))
    assert all(found[("Foreign", m, f)] == found[("PIDC", m, f)] and len(found[("PIDC", m, f)]) == 1
               for m in MODES for f in paper.FREQUENCIES)
    capsys.readouterr()
    assert main(args[:-1]) == 2          # without the mapping: refused before anything runs, naming the way out
    assert "check-controller --ports" in capsys.readouterr().err
    with pytest.raises(ScenarioError, match="--ports maps a controller FMU's own names: name a controller FMU too"):
        controllers_of(["PIDC"], "defaults", RENAMED)
