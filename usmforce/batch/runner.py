"""The batch: load a sweep, run what is not done on an executor, write each result as it arrives."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from usmforce import paths
from usmforce.errors import EXIT_FAILED
from usmforce.batch import BatchError
from usmforce.batch.bundle import make_bundle
from usmforce.batch.executors import ClusterLost, executor
from usmforce.batch.results import cell, run_inputs, status, write_tables
from usmforce.batch.sweep import Sweep, load_sweep, planned, precheck
from usmforce.batch.tasks import task_fmu
from usmforce.files import check_replaceable, remove_folder, remove_stale_partials, results_lock, write_folder
from usmforce.progress import Tally
from usmforce.reports.tables import mn
from usmforce.experiments.verdicts import note

@dataclass
class BatchSummary:
    out: Path
    total: int
    skipped: int      # already done before this invocation
    ran: int          # computed now
    done: int         # done after this invocation
    failed: int
    missing: int
    wall: float
    not_stable: int = 0   # done, but with a verdict other than stable (batch.md's verdict column)


def systems_note(sweep: Sweep) -> str:
    """", FMUs of <system>" for the progress header, e.g. ./ssp/native for native FMUs."""
    systems = sorted({str(r.scenario.system) for r in sweep.runs})
    return f", FMUs of {', '.join(systems[:3])}" + (f" and {len(systems) - 3} more" if len(systems) > 3 else "")


def run_line(res: dict) -> str:
    """The progress text of a finished run: its measured-force errors and wall time."""
    m = res["metrics"]["measured"]
    return f"e_rms {mn(m['e_rms'])} mN  e_max {mn(m['e_max'])} mN  ({res['wall_s']:.1f} s){note(res['metrics'])}"


def dry_run(sweep_path, out=None, flavour="auto") -> str:
    """What `usmforce batch --dry-run` prints: every run's id, status in `out` and axis values; runs nothing.
    It checks first what a run checks first (the FMUs are there, every parameter name exists: precheck)."""
    sweep = load_sweep(sweep_path, flavour)
    precheck(sweep)
    out = Path(out) if out else paths.results_dir("batch", sweep.name)
    st = status(sweep, out) if (out / "runs").is_dir() else {r.id: "missing" for r in sweep.runs}
    keys = [a.key for a in sweep.axes]
    lines = [f"batch {sweep.name} (dry run, nothing is run): {len(sweep.runs)} runs "
             f"({' x '.join(f'{len(a.labels)} {a.key}' for a in sweep.axes)}){systems_note(sweep)}, "
             f"results in {out}",
             f"  {sum(v == 'done' for v in st.values())} done, {sum(v == 'failed' for v in st.values())} failed, "
             f"{sum(v == 'missing' for v in st.values())} missing: a run would compute the failed and missing ones",
             "", "\t".join(["id", "status", *keys])]
    for run in sweep.runs:
        lines.append("\t".join([run.id, st[run.id], *(cell(run.params[k]) if not isinstance(run.params[k], float)
                                                      else repr(run.params[k]) for k in keys)]))
    return "\n".join(lines)


def run_batch(sweep_path, out=None, workers=None, scheduler=None, echo=print, plots=True,
              flavour="auto", metrics_only: bool = False) -> BatchSummary:
    """Run a sweep file's runs that are not done (see usmforce.batch). flavour: as load_sweep (default
    "auto": the native FMUs when they are built and the sweep names no system of its own)."""
    sweep = load_sweep(sweep_path, flavour)
    return run_sweep(sweep, Path(out) if out else paths.results_dir("batch", sweep.name), workers, scheduler, echo, plots,
                     metrics_only)


def _store(runs_dir: Path, sweep: Sweep, run, res: dict | None, err: str | None) -> str | None:
    """Write a finished task's files into runs/<id>/ (or runs/<id>.failed/ with error.json); returns its error
    (None: done)."""
    info = run_inputs(run, sweep)
    if err is None and not res["ok"]:
        err = res["error"]
    if res is not None:
        info["computed"] = res["computed"]
    files = dict(res["files"]) if res is not None else {}
    if err is None:
        files["run.json"] = (json.dumps(info, indent=2) + "\n").encode()
        write_folder(runs_dir, run.id, files)
        remove_folder(runs_dir / f"{run.id}.failed")
        return None
    info["error"] = err
    files["run.json"] = (json.dumps(info, indent=2) + "\n").encode()
    # the run's own error (its kind, exit code, a bug's traceback), or the executor's (the worker died, ...)
    record = (res or {}).get("error_record") or {"error": err, "kind": "WorkerError", "exit_code": EXIT_FAILED}
    err_doc = {"id": run.id, "axes": run.params, **record}
    files["error.json"] = (json.dumps(err_doc, indent=2) + "\n").encode()
    write_folder(runs_dir, f"{run.id}.failed", files)
    return err


def run_sweep(sweep: Sweep, out: Path, workers=None, scheduler=None, echo=print, plots=True,
              metrics_only: bool = False) -> BatchSummary:
    """Run the sweep's runs that are not done into `out` (see usmforce.batch), holding the folder's lock.
    metrics_only: each run keeps metrics.json, provenance and run.json, no time series and no plot (large
    batches)."""
    with results_lock(out, None, f"usmforce batch {sweep.name}"):
        return _run_unlocked(sweep, out, workers, scheduler, echo, plots, metrics_only)


def _run_unlocked(sweep: Sweep, out: Path, workers, scheduler, echo, plots, metrics_only) -> BatchSummary:
    t0 = time.perf_counter()
    try:
        skipped, ran = execute(sweep, out, workers, scheduler, echo, metrics_only,
                               on_progress=lambda: write_tables(sweep, out))
    except ClusterLost as lost:
        rows = write_tables(sweep, out)
        n_done = sum(r["status"] == "done" for r in rows)
        raise ClusterLost(f"{lost}; {n_done} of {len(rows)} runs are done and kept in {out}; the same command "
                          f"resumes with the missing ones") from None
    except BaseException:   # Ctrl-C, a refused input: the table says what is done
        if sweep.runs_dir(out).is_dir():
            write_tables(sweep, out)
        raise
    rows = write_tables(sweep, out)
    if plots:
        from usmforce.reports.sweep_plots import sweep_plots
        for p in sweep_plots(sweep, rows, out):
            echo(f"  plot {p}")
    n_done = sum(r["status"] == "done" for r in rows)
    n_failed = sum(r["status"] == "failed" for r in rows)
    unstable = [r for r in rows if r.get("verdict") not in (None, "", "stable")]
    summary = BatchSummary(out, len(rows), skipped, ran, n_done, n_failed, len(rows) - n_done - n_failed,
                           time.perf_counter() - t0, len(unstable))
    echo(f"batch {sweep.name}: {n_done} of {len(rows)} runs done, {n_failed} failed; table {out / 'batch.md'}")
    return summary


def execute(sweep: Sweep, out: Path, workers=None, scheduler=None, echo=print, metrics_only: bool = False,
            on_progress=None, what: str = "batch", on_start=None) -> tuple:
    """Run the sweep's runs that are not done into sweep.runs_dir(out) on an executor, writing each finished
    run at once (runs/<id>/ or runs/<id>.failed/ with error.json and run.json): the one way every collection of
    runs is run (batch, robust, sensitivity, check-controller, suite). The caller holds the folder's lock.
    on_start() is called once the inputs passed their checks, before the first run (also when none is left to
    run); on_progress() at most every 2 s while runs finish. Returns (runs already done, runs run now);
    raises ClusterLost (the finished runs kept) when a dask cluster goes away."""
    runs_dir = sweep.runs_dir(out)
    runs_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(runs_dir)
    # every run resolved once (sweep.planned): its check, the hashes its record compares, the bundle's FMUs, its plan
    with planned(sweep, sweep.runs) as plans:
        st = status(sweep, out)
        todo = [r for r in sweep.runs if st[r.id] != "done"]
        for r in todo:   # a folder of the user's with a run's id: refused before anything runs
            check_replaceable(runs_dir / r.id)
            check_replaceable(runs_dir / f"{r.id}.failed")
        skipped = len(sweep.runs) - len(todo)
        echo(f"{what} {sweep.name}: {len(sweep.runs)} runs, {skipped} already done, {len(todo)} to run "
             f"({systems_note(sweep)[2:]}); results in {out}")
        if not todo:
            if on_start is not None:
                on_start()
            return skipped, 0
        digest, data, tables = make_bundle(todo, plans)
    items = [(r.id, (r.id, tables[r.id], metrics_only)) for r in todo]
    by_id = {r.id: r for r in todo}
    if on_start is not None:
        on_start()
    ex = executor(workers, scheduler, (digest, data))
    echo(f"  on {ex.description}")
    tally = Tally(len(todo), echo, already=skipped)
    last = time.perf_counter()
    try:
        for rid, res, err in ex.imap(task_fmu, items):
            err = _store(runs_dir, sweep, by_id[rid], res, err)
            tally.finished(rid, run_line(res) if err is None else "", err)
            if on_progress is not None and time.perf_counter() - last > 2.0:
                on_progress()
                last = time.perf_counter()
    finally:
        ex.close()
    return skipped, len(todo)
