"""Batches (usmforce.batch.sweep) and tuning (usmforce.tuning.tune) on short scenarios (1-1.5 s)."""
from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from usmforce.batch.sweep import load_sweep
from usmforce.batch.runner import run_batch
from usmforce.cli import main
from usmforce.files import read_csv
from usmforce.experiments.run import run_scenario
from usmforce.experiments.scenario import ScenarioError
from usmforce.ssp.read import read_ssv
from conftest import ROOT

PAPER_BASE = ROOT / "scenarios" / "paper" / "base.toml"


@pytest.fixture(autouse=True)
def _built():
    if not (ROOT / "ssp" / "resources" / "USMPlant.fmu").is_file():
        pytest.fail("ssp/resources/*.fmu missing: run `usmforce build`")


def _short_base(tmp_path: Path, stop=1.0) -> Path:
    p = tmp_path / "short.toml"
    p.write_text(f'base = "{PAPER_BASE}"\nstop_time = {stop}\nmetrics_window = [0.5, {stop}]\n')
    return p


def _sweep(tmp_path: Path, axes: str, name="sweep") -> Path:
    _short_base(tmp_path)
    p = tmp_path / f"{name}.toml"
    p.write_text(f'base = "short.toml"\n[axes]\n{axes}\n')
    return p


def _metrics(out: Path) -> dict:
    return {d.name: json.loads((d / "metrics.json").read_text())
            for d in (out / "runs").iterdir() if (d / "metrics.json").is_file()}


def test_local_and_localcluster_give_the_same_metrics(tmp_path):
    distributed = pytest.importorskip("distributed")
    sweep = _sweep(tmp_path, 'variant = ["BCITSMC", "PIDC"]\n"reference.frequency" = [0.5, 1.0]')
    local = run_batch(sweep, tmp_path / "local", workers=2, echo=lambda s: None, plots=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None,
                                  processes=True) as cluster:
        dask = run_batch(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, echo=lambda s: None,
                         plots=False)
    assert (local.done, dask.done, local.failed, dask.failed) == (4, 4, 0, 0)
    a, b = _metrics(tmp_path / "local"), _metrics(tmp_path / "dask")
    assert sorted(a) == sorted(b) and len(a) == 4
    for rid in a:
        for section in ("measured", "true", "effort"):
            assert a[rid][section] == b[rid][section], (rid, section)
    # second path: the plain single-run runner in this process, without bundle or workers
    s = load_sweep(sweep)
    run = s.runs[0]
    direct = run_scenario(run.scenario, tmp_path / "direct")
    assert direct.metrics["measured"] == a[run.id]["measured"]
    # the axis value reached the simulation: f_ref recorded = the reference core at that frequency
    from usmforce.plant.reference import ForceReference
    for run in s.runs:
        names, data = read_csv(tmp_path / "local" / "runs" / run.id / "timeseries.csv")
        ref = ForceReference(run.scenario.overrides["reference"])
        h = run.scenario.step_size  # the reference publishes value(t_k + h) after its step from t_k
        expected = [ref.value(0.0)] + [ref.value((k - 1) * h + h) for k in range(1, len(data))]
        np.testing.assert_array_equal(data[:, names.index("reference.f_ref")], expected)
        table = (tmp_path / "local" / "batch.csv").read_text()
        assert run.id in table


def test_killed_batch_resumes_without_recomputing_or_losing_runs(tmp_path):
    sweep = _sweep(tmp_path, 'variant = ["BCITSMC", "PIDC"]\n"reference.frequency" = [0.25, 0.5, 1.0]')
    out = tmp_path / "out"
    log = open(tmp_path / "log.txt", "w")
    proc = subprocess.Popen([sys.executable, "-m", "usmforce.cli", "batch", str(sweep), "--out", str(out),
                             "--workers", "1"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 90
    try:
        while time.time() < deadline and len(list(out.glob("runs/*/metrics.json"))) < 2:
            assert proc.poll() is None, (tmp_path / "log.txt").read_text()
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch's own process group (client and worker)
        proc.wait()
    killed_at = time.time_ns()
    finished = {d.name: d for d in (out / "runs").iterdir() if not d.name.startswith(".")}
    assert 2 <= len(finished) < 6, "the batch should be killed midway"
    before = {}
    for name, d in finished.items():
        assert (d / "metrics.json").is_file() and (d / "run.json").is_file()   # every folder is whole
        before[name] = ((d / "metrics.json").stat().st_ino, (d / "metrics.json").stat().st_mtime_ns,
                        json.loads((d / "run.json").read_text())["computed"])
    s = run_batch(sweep, out, workers=2, echo=lambda m: None, plots=False)
    assert (s.total, s.skipped, s.ran, s.done, s.failed, s.missing) == (6, len(finished), 6 - len(finished), 6, 0, 0)
    for name, (ino, mtime, computed) in before.items():
        d = out / "runs" / name
        assert ((d / "metrics.json").stat().st_ino, (d / "metrics.json").stat().st_mtime_ns) == (ino, mtime)
        assert json.loads((d / "run.json").read_text())["computed"] == computed
    all_runs = [d for d in (out / "runs").iterdir() if not d.name.startswith(".")]
    assert sorted(d.name for d in all_runs) == sorted(r.id for r in load_sweep(sweep).runs)
    for d in all_runs:
        if d.name not in before:  # computed once, by the second invocation
            assert json.loads((d / "run.json").read_text())["computed"]["time_ns"] > killed_at
    assert not list((out / "runs").glob(".*"))  # no partial folders left
    assert run_batch(sweep, out, echo=lambda m: None, plots=False).ran == 0


def test_a_failing_run_is_recorded_and_the_others_finish(tmp_path, capsys):
    # rho must lie in (0, 1) (controller_fmu.bcitsmc): the FMU rejects 1.5 at instantiation
    sweep = _sweep(tmp_path, '"controller.rho" = [0.5, 1.5, 0.7]')
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--workers", "2"]) == 3   # some runs failed
    err = capsys.readouterr().err   # progress lines, then the one error line
    errors = [x for x in err.strip().splitlines() if x.startswith("usmforce batch: error:")]
    assert len(errors) == 1 and "1 of 3 runs failed" in errors[0] and err.strip().splitlines()[-1] == errors[0]
    runs = {r.params["controller.rho"]: r.id for r in load_sweep(sweep).runs}
    bad = out / "runs" / f"{runs[1.5]}.failed" / "error.json"
    assert "rho" in json.loads(bad.read_text())["error"]
    assert not (out / "runs" / runs[1.5]).exists()
    for rho in (0.5, 0.7):
        assert (out / "runs" / runs[rho] / "metrics.json").is_file()
    rows = {line.split(",")[0]: line for line in (out / "batch.csv").read_text().splitlines()[1:]}
    assert ",failed," in rows[runs[1.5]] and "rho" in rows[runs[1.5]]
    assert ",done," in rows[runs[0.5]] and ",done," in rows[runs[0.7]]
    again = run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False)
    assert (again.skipped, again.ran, again.failed) == (2, 1, 1)  # only the failed run is retried


def test_tuning_improves_on_the_starting_gains_and_the_fmus_agree(tmp_path):
    from usmforce.tuning.space import BOUNDS
    from usmforce.tuning.tune import tune
    base = _short_base(tmp_path, stop=1.5)
    train = tmp_path / "train.toml"
    # start from PIDC's design values (its table holds tuned values; tuning must improve on a start)
    train.write_text(f'base = "{base}"\n[reference]\nfrequency = 0.75\namplitude = 0.08\n[plant]\nseed = 1\n'
                     '[controller]\nK_P = 2.0e4\nK_I = 2.0e5\nK_D = 150.0\n')
    quiet = lambda m: None  # noqa: E731
    r = tune("PIDC", str(train), 20, out=tmp_path / "PIDC.ssv", workers=2, echo=quiet, work_dir=tmp_path)
    assert r.evaluations == 20
    assert r.best_objective < r.start_objective
    gains = read_ssv(tmp_path / "PIDC.ssv")
    assert gains == r.best_gains
    for name, lo, hi, _ in BOUNDS["PIDC"]:
        assert lo <= gains[name] <= hi
    # the FMU co-simulation from the written .ssv gives the in-process objective bit for bit
    assert r.fmu_e_rms == r.best_objective
    # rerun: every evaluation comes from the cache, same result
    again = tune("PIDC", str(train), 20, out=tmp_path / "PIDC.ssv", workers=1, check_fmu=False, echo=quiet,
                 work_dir=tmp_path)
    assert again.summary["reused_from_cache"] == 20 and again.best_gains == r.best_gains


def test_axis_expansion_and_stable_ids(tmp_path):
    a = _sweep(tmp_path, '"plant.k_e" = {start = 1000.0, stop = 8000.0, num = 4, scale = "log"}\n'
                         '"reference.frequency" = {start = 0.25, stop = 1.0, num = 4}\n'
                         '"plant.seed" = {random = "uniform", low = 0.0, high = 10.0, n = 3, seed = 5}', "a")
    b = _sweep(tmp_path, '"plant.seed" = {random = "uniform", low = 0.0, high = 10.0, n = 3, seed = 5}\n'
                         '"reference.frequency" = {start = 0.25, stop = 1.0, num = 4}\n'
                         '"plant.k_e" = {start = 1000.0, stop = 8000.0, num = 4, scale = "log"}', "b")
    sa, sb = load_sweep(a), load_sweep(b)
    assert len(sa.runs) == 48
    assert {r.id for r in sa.runs} == {r.id for r in sb.runs}  # ids do not depend on the axes' order
    ax = {x.key: x.values for x in sa.axes}
    np.testing.assert_allclose(ax["plant.k_e"], [1000.0, 2000.0, 4000.0, 8000.0])
    assert ax["reference.frequency"] == [0.25, 0.5, 0.75, 1.0]
    assert ax["plant.seed"] == list(np.random.default_rng(5).uniform(0.0, 10.0, 3))
    r = sa.runs[5]
    assert r.scenario.overrides["plant"]["k_e"] == r.params["plant.k_e"]
    assert r.scenario.stop_time == 1.0  # from the base


@pytest.mark.parametrize("axes, needle", [
    ('"plant.k_e" = []', "'plant.k_e': empty list"),
    ('"plant" = [1, 2]', "'plant' is a table"),
    ('"stop_tim" = [1.0]', "'stop_tim' is not a scenario key"),
    ('"reference.frequency" = {start = 0.1, stop = 1.0}', "missing 'num'"),
    ('"reference.frequency" = {start = 0.1, stop = 1.0, num = 0}', "'num' must be a whole number"),
    ('"plant.seed" = {random = "normal", low = 0, high = 1, n = 2, seed = 1}', "use 'uniform' or 'loguniform'"),
    ('"reference.frequency" = ["fast"]', "key 'reference.frequency': expected a number"),
    ('"reference.frequency" = [0.5, 0.5]', "repeated value"),
    ('setup = [{variant = "PIDC"}]', "needs an 'id'"),
])
def test_bad_sweep_files_name_the_file_and_the_key(tmp_path, axes, needle):
    sweep = _sweep(tmp_path, axes)
    with pytest.raises(ScenarioError) as exc:
        load_sweep(sweep)
    assert str(sweep) in str(exc.value) and needle in str(exc.value), str(exc.value)


def test_a_batch_run_records_its_provenance(tmp_path):
    """Every result folder says what made it: the resolved parameters the run used, the sha256 of its FMUs, the
    master options and the units of each column."""
    import hashlib
    from usmforce.batch.runner import run_batch
    sweep = tmp_path / "s.toml"
    (tmp_path / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = 0.5\n'
                                         'metrics_window = [0.1, 0.5]\ncommand_delay = 2\n')
    sweep.write_text('base = "short.toml"\n[axes]\n"plant.seed" = [3]\n')
    s = run_batch(sweep, tmp_path / "out", workers=1, echo=lambda *a: None, plots=False, flavour="native")
    run = next((tmp_path / "out" / "runs").iterdir())
    doc = json.loads((run / "provenance.json").read_text())
    assert s.done == 1
    assert doc["components"]["plant"]["parameters"]["seed"] == 3 and doc["seeds"]["plant.seed"] == 3
    assert doc["master"]["command_delay"] == 2 and doc["master"]["delays"] == {"plant.u": 2}
    fmu = ROOT / "ssp" / "native" / "resources" / "BCITSMC.fmu"
    assert doc["components"]["controller"]["sha256"] == hashlib.sha256(fmu.read_bytes()).hexdigest()
    assert doc["components"]["controller"]["parameters"]["k_1"] == \
        json.loads((ROOT / "controller_fmu" / "tuned.json").read_text())["BCITSMC"]["gains"]["k_1"]
    units = {c["name"]: c["unit"] for c in json.loads((run / "columns.json").read_text())["columns"]}
    assert units["plant.f"] == "N" and units["controller.u"] == "V" and units["time"] == "s"


def test_a_sweep_with_the_engine_key_of_earlier_versions_is_refused_with_the_way_out(tmp_path):
    (tmp_path / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\n')
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "short.toml"\nengine = "cores"\n[axes]\n"plant.seed" = [3]\n')
    with pytest.raises(ScenarioError, match="key 'engine': there is one engine now, the FMUs .*: remove the key"):
        load_sweep(sweep)


def test_metrics_only_batch_keeps_the_metrics_and_drops_series_and_plots(tmp_path):
    (tmp_path / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = 1.0\n'
                                         'metrics_window = [0.5, 1.0]\n')
    (tmp_path / "sweep.toml").write_text('base = "short.toml"\n[axes]\nvariant = ["PIDC", "FPI"]\n')
    quiet = dict(workers=2, echo=lambda *_: None, plots=False)
    full = run_batch(tmp_path / "sweep.toml", tmp_path / "full", **quiet)
    light = run_batch(tmp_path / "sweep.toml", tmp_path / "light", metrics_only=True, **quiet)
    assert full.done == light.done == 2
    drop = ("wall_time_s", "real_time_factor")
    for run in (tmp_path / "full" / "runs").iterdir():
        twin = tmp_path / "light" / "runs" / run.name
        assert {p.name for p in twin.iterdir()} == {p.name for p in run.iterdir()} - {"timeseries.csv", "force.png"}
        a, b = (json.loads((d / "metrics.json").read_text()) for d in (run, twin))
        assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}


def test_damaged_run_files_are_recomputed_on_resume_with_a_line_naming_them(tmp_path, caplog):
    """A truncated metrics.json, one with the wrong content and a run.json that is not an object are not
    counted as done: the next call computes those runs again (naming each file) and gives the metrics of
    the first call, while the intact run is left as it was. Before, garbage stopped every resume with an
    internal error and wrong content counted as done with an empty row."""
    sweep = _sweep(tmp_path, 'variant = ["BCITSMC", "PIDC", "SMCC", "ITSMC"]')
    out = tmp_path / "out"
    run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False)
    first = _metrics(out)
    ids = sorted(first)
    runs = out / "runs"
    (runs / ids[0] / "metrics.json").write_text('{"measured": {"e_rms": 0.00')          # truncated
    (runs / ids[1] / "metrics.json").write_text('{"measured": {"e_rms": "small"}}\n')    # valid JSON, wrong content
    (runs / ids[2] / "run.json").write_text('[1, 2]\n')                                  # valid JSON, not an object
    intact = (runs / ids[3] / "metrics.json").stat().st_mtime_ns
    with caplog.at_level(logging.WARNING, logger="usmforce.batch"):
        s = run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False)
    assert (s.ran, s.skipped, s.done) == (3, 1, 4)
    for rid in ids[:3]:
        assert f"{runs / rid / 'metrics.json'}: damaged" in caplog.text
    again = _metrics(out)
    assert all(again[r]["measured"] == first[r]["measured"] and again[r]["true"] == first[r]["true"] for r in ids)
    assert (runs / ids[3] / "metrics.json").stat().st_mtime_ns == intact


def test_a_second_batch_on_the_same_results_folder_is_refused(tmp_path):
    """While one batch holds a results folder, another on it is refused with a message naming the holder (before,
    both ran everything into the same folder); once it is released the batch runs."""
    import fcntl
    from usmforce.errors import ResultsFolderError
    sweep = _sweep(tmp_path, 'variant = ["PIDC"]')
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("pid 4242\n")
        held.flush()
        with pytest.raises(ResultsFolderError, match=r"another process is writing these results \(pid 4242\)"):
            run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False)
        assert not (out / "runs").exists()
    assert run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False).ran == 1


def _die_once(payload, marker: str, value):
    """A task that kills its worker process the first time (marker file absent), then returns `value`."""
    if not os.path.exists(marker):
        Path(marker).touch()
        os._exit(9)
    return value


class _Lines(logging.Handler):
    """The usmforce logger's messages, whatever the logger's propagation (the CLI's configure turns it off)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def test_a_dead_local_worker_is_replaced_with_a_line_naming_the_runs_in_flight(tmp_path):
    """A worker that dies is replaced and its run resubmitted (the result arrives), and a warning names the
    runs that were in flight (before: replaced without a word)."""
    from usmforce.batch.executors import LocalExecutor
    from usmforce.progress import LOG
    (tmp_path / "b.marker").touch()
    lines = _Lines()
    LOG.addHandler(lines)
    ex = LocalExecutor(1)
    try:
        got = {k: (r, e) for k, r, e in ex.imap(_die_once, [("a", (str(tmp_path / "a.marker"), 1)),
                                                             ("b", (str(tmp_path / "b.marker"), 2))])}
    finally:
        ex.close()
        LOG.removeHandler(lines)
    assert got == {"a": (1, None), "b": (2, None)}
    assert len(lines.lines) == 1 and "a worker process died" in lines.lines[0], lines.lines
    assert lines.lines[0].endswith("again: a")


def test_losing_every_dask_worker_is_a_clear_error_that_keeps_the_finished_runs(tmp_path, monkeypatch):
    """All workers of the cluster gone in the middle of a batch: BatchError (exit 3) naming the cluster, that no
    worker is left and how many runs are kept, the finished runs on disk (before: FutureCancelledError, an
    internal error, or a batch waiting forever)."""
    distributed = pytest.importorskip("distributed")
    from usmforce.batch.executors import ClusterLost, DaskExecutor
    monkeypatch.setattr(DaskExecutor, "POLL_S", 0.5)
    monkeypatch.setattr(DaskExecutor, "GRACE_S", 2.0)
    sweep = _sweep(tmp_path, 'variant = ["BCITSMC", "PIDC", "SMCC", "ITSMC"]')
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None,
                                  processes=True) as cluster:
        def echo(line):
            if line.startswith("[1/"):   # the first run is done: the cluster loses its only worker
                cluster.scale(0)
        with pytest.raises(ClusterLost) as info:
            run_batch(sweep, out, scheduler=cluster.scheduler_address, echo=echo, plots=False)
    kept = _metrics(out)
    assert 1 <= len(kept) < 4
    assert info.value.exit_code == 3
    msg = str(info.value)
    assert "no worker is left on the cluster" in msg and f"{len(kept)} of 4 runs are done and kept in {out}" in msg, msg


def test_run_ids_keep_each_name_apart_from_its_value():
    """k_1 = 0.03 reads `k_1=0.03`, not `k_10.03`; text values first, numbers by key; the digest names the run."""
    from usmforce.batch.sweep import run_id
    rid = run_id({"controller.k_1": 0.03, "reference.frequency": 0.25, "variant": "PIDC", "plant.seed": 2})
    assert rid.startswith("PIDC_k_1=0.03_seed=2_frequency=0.25-")   # controller., plant., reference. and len(rid.rsplit("-", 1)[1]) == 10


def test_tuning_on_a_dask_cluster_ships_the_native_fmus_and_scores_as_locally(tmp_path, monkeypatch):
    """The tuner's evaluations on dask workers run the native FMUs the bundle brought them (not ./ssp/native): the
    same objective for every candidate as on local workers."""
    distributed = pytest.importorskip("distributed")
    from usmforce.tuning.tune import tune
    monkeypatch.chdir(ROOT)
    scenario = _short_base(tmp_path)
    kw = dict(workers=1, echo=lambda *a: None, check_fmu=False)
    local = tune("PIDC", str(scenario), 10, out=tmp_path / "local" / "PIDC.ssv", **kw)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None, processes=True) as c:
        dask = tune("PIDC", str(scenario), 10, out=tmp_path / "dask" / "PIDC.ssv", scheduler=c.scheduler_address,
                    **kw)
    assert (dask.best_gains, dask.best_objective, dask.start_objective) == \
        (local.best_gains, local.best_objective, local.start_objective)
    evals = [json.loads(line) for line in (tmp_path / "dask" / "PIDC.evals.jsonl").read_text().splitlines()]
    assert len(evals) == 10 and all(e["error"] is None for e in evals)


def test_a_failed_runs_error_json_keeps_its_kind_exit_code_and_a_bugs_traceback(tmp_path, monkeypatch):
    """Errors cross the process boundary as records, not strings: a run refused at set-up is the kind the API raises
    for it (exit 2), a run that fails while simulating a RunError (exit 3), and an unexpected exception in a worker
    a bug (exit 4) with its traceback."""
    from usmforce.batch import tasks
    from usmforce.batch.bundle import make_bundle
    from usmforce.batch.runner import run_batch
    (tmp_path / "short.toml").write_text(f'base = "{PAPER_BASE}"\nstop_time = 0.5\nmetrics_window = [0.1, 0.5]\n')
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "short.toml"\n[axes]\nsetup = [{ id = "good" }, { id = "refused", controller = { rho = 1.5 } },'
                     ' { id = "diverged", plant = { f_range = 0.08 } }]\n')
    s = run_batch(sweep, tmp_path / "out", workers=1, echo=lambda *a: None, plots=False, flavour="native")
    assert (s.done, s.failed) == (1, 2)
    docs = {p.name.split("-")[0]: json.loads((p / "error.json").read_text())
            for p in (tmp_path / "out" / "runs").glob("*.failed")}
    assert (docs["refused"]["kind"], docs["refused"]["exit_code"]) == ("FmuError", 2)
    assert "rho = 1.5 is outside its admissible range" in docs["refused"]["error"]
    assert (docs["diverged"]["kind"], docs["diverged"]["exit_code"]) == ("RunError", 3)
    assert "beyond the sensor range" in docs["diverged"]["error"]
    assert not any("traceback" in d for d in docs.values())
    # a bug in a worker: its traceback travels with it
    from usmforce.batch.sweep import planned
    sw = load_sweep(sweep, "native")
    with planned(sw, sw.runs[:1]) as plans:
        digest, data, tables = make_bundle(sw.runs[:1], plans)

    def broken(*a, **k):
        raise KeyError("a bug")
    monkeypatch.setattr("usmforce.experiments.run.run_scenario", broken)
    res = tasks.task_fmu((digest, data), sw.runs[0].id, tables[sw.runs[0].id])
    rec = res["error_record"]
    assert not res["ok"] and (rec["kind"], rec["exit_code"]) == ("KeyError", 4) and rec["error"] == "KeyError: 'a bug'"
    assert "Traceback (most recent call last)" in rec["traceback"] and "broken" in rec["traceback"]


def test_a_worker_runs_the_clients_plan_without_the_ssp(tmp_path):
    """Each run is resolved once, on the client (usmforce.batch.sweep.planned): the bundle holds the FMUs its plan
    names and the worker runs the plan as it is. A worker whose system folder is gone gives the same result as a
    run resolved where the system is."""
    import shutil
    from usmforce.batch import tasks
    from usmforce.batch.bundle import make_bundle
    from usmforce.batch.sweep import planned
    system = tmp_path / "system"
    shutil.copytree(ROOT / "ssp" / "native", system)
    (tmp_path / "short.toml").write_text(f'base = "{PAPER_BASE}"\nsystem = "{system}"\nstop_time = 0.5\n'
                                         'metrics_window = [0.1, 0.5]\n')
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "short.toml"\n[axes]\n"controller.k_1" = [0.02, 0.05]\n')
    sw = load_sweep(sweep)
    from usmforce.experiments.provenance import input_hashes
    with planned(sw, sw.runs) as plans:
        digest, data, tables = make_bundle(sw.runs, plans)
        direct = {r.id: run_scenario(r.scenario, tmp_path / "direct").metrics["measured"] for r in sw.runs}
        # the hashes a run's record compares come with its plan: the same as reading the system again
        assert all(plans[r.id].inputs == input_hashes(r.scenario) and plans[r.id].inputs for r in sw.runs)
    shutil.rmtree(system)                                   # the worker never opens the SSP
    for r in sw.runs:
        res = tasks.task_fmu((digest, data), r.id, tables[r.id], True)
        assert res["ok"], res["error"]
        assert res["metrics"]["measured"] == direct[r.id]
        prov = json.loads(res["files"]["provenance.json"])
        assert prov["scenario"]["system"] == str(system)       # the run's record names the user's system
        assert prov["components"]["controller"]["parameters"]["k_1"] == r.params["controller.k_1"]
