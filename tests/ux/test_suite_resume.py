"""A suite resumes as a batch does: after Ctrl-C only the runs not done run again, a run whose inputs changed
is computed again, and the summary files of an earlier run never stand unmarked beside other runs."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from usmforce.studies.suite import run_suite
from conftest import ROOT

RUNS = ("a_BCITSMC", "b_PIDC", "c_SMCC")


def _suite(tmp: Path, stop_time: float = 0.3) -> Path:
    runs = "".join(f'[[runs]]\nid = "{rid}"\nvariant = "{rid.split("_")[1]}"\n' for rid in RUNS)
    (tmp / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = {stop_time}\n'
                                    f'metrics_window = [0.1, {stop_time}]\n')
    path = tmp / "mini.toml"
    path.write_text(f'title = "mini"\nbase = "short.toml"\n' + runs)
    return path


class Interrupt:
    """An echo that presses Ctrl-C after the first finished run."""

    def __init__(self):
        self.lines = []

    def __call__(self, line):
        self.lines.append(line)
        if line.startswith("[1/"):
            raise KeyboardInterrupt


def _stamp(folder: Path) -> tuple:
    st = (folder / "metrics.json").stat()
    return st.st_ino, st.st_mtime_ns


def test_a_suite_stopped_by_ctrl_c_marks_its_table_and_runs_only_the_rest_again(tmp_path):
    suite = _suite(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        run_suite(str(suite), tmp_path / "out", echo=Interrupt(), workers=1)
    d = tmp_path / "out" / "mini"
    done = [rid for rid in RUNS if (d / rid / "metrics.json").is_file()]
    assert len(done) == 1, sorted(p.name for p in d.iterdir())
    table = (d / "table.md").read_text()
    assert table.startswith("**Incomplete:** the suite stopped after 1 of 3 runs"), table
    summary = {e["id"]: e for e in json.loads((d / "summary.json").read_text())}
    assert summary[done[0]]["metrics"] is not None
    assert all(summary[rid]["error"] == "not run" for rid in RUNS if rid != done[0])
    kept = _stamp(d / done[0])

    lines = []
    run_suite(str(suite), tmp_path / "out", echo=lines.append, show=lambda *a: None, workers=1)
    assert any(line.startswith("suite mini: 3 runs, 1 already done, 2 to run") for line in lines), lines
    assert _stamp(d / done[0]) == kept                      # the finished run is not computed again
    table = (d / "table.md").read_text()
    assert "Incomplete" not in table and all(f"| {rid.split('_')[1]} |" in table for rid in RUNS), table

    # the same numbers as a suite run in one go
    run_suite(str(suite), tmp_path / "fresh", echo=lambda *a: None, show=lambda *a: None, workers=1)
    assert (tmp_path / "fresh" / "mini" / "table.md").read_text() == table
    for rid in RUNS:
        assert json.loads((d / rid / "metrics.json").read_text())["measured"] == \
            json.loads((tmp_path / "fresh" / "mini" / rid / "metrics.json").read_text())["measured"]


def test_a_suite_computes_again_the_runs_whose_inputs_changed_and_drops_stale_summaries(tmp_path):
    suite = _suite(tmp_path)
    run_suite(str(suite), tmp_path / "out", echo=lambda *a: None, show=lambda *a: None, workers=1)
    d = tmp_path / "out" / "mini"
    kept = {rid: _stamp(d / rid) for rid in RUNS}
    text = suite.read_text().replace('variant = "PIDC"\n', 'variant = "PIDC"\nplant = { seed = 9 }\n')
    suite.write_text(text)
    (d / "old_figure.png").write_bytes(b"an earlier run's figure")
    lines = []
    run_suite(str(suite), tmp_path / "out", echo=lines.append, show=lambda *a: None, workers=1)
    assert any(line.startswith("suite mini: 3 runs, 2 already done, 1 to run") for line in lines), lines
    assert _stamp(d / "b_PIDC") != kept["b_PIDC"]
    assert all(_stamp(d / rid) == kept[rid] for rid in ("a_BCITSMC", "c_SMCC"))
    assert json.loads((d / "b_PIDC" / "run.json").read_text())["scenario"]["plant"]["seed"] == 9
    assert not (d / "old_figure.png").exists()


def test_two_runs_of_one_id_in_a_suite_and_its_includes_are_refused(tmp_path):
    from usmforce.experiments.scenario import ScenarioError
    suite = _suite(tmp_path)
    (tmp_path / "outer.toml").write_text(f'title = "outer"\nbase = "short.toml"\n'
                                         'includes = ["mini"]\n[[runs]]\nid = "a_BCITSMC"\nvariant = "ITSMC"\n')
    with pytest.raises(ScenarioError, match="run id 'a_BCITSMC' appears twice"):
        run_suite(str(tmp_path / "outer.toml"), tmp_path / "out", echo=lambda *a: None)
    assert suite.is_file() and not (tmp_path / "out" / "outer").exists()


def test_a_suite_refused_before_its_first_run_leaves_the_earlier_summaries_as_they_were(tmp_path):
    suite = _suite(tmp_path)
    run_suite(str(suite), tmp_path / "out", echo=lambda *a: None, show=lambda *a: None, workers=1)
    d = tmp_path / "out" / "mini"
    before = {n: (d / n).read_bytes() for n in ("table.md", "summary.json")}
    suite.write_text(suite.read_text().replace('variant = "PIDC"\n', 'variant = "PIDC"\ncontroller = { K_Q = 1.0 }\n'))
    from usmforce.experiments.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="K_Q"):
        run_suite(str(suite), tmp_path / "out", echo=lambda *a: None, workers=1)
    assert {n: (d / n).read_bytes() for n in before} == before
