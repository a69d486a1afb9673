"""The results folder of a batch: which runs are done, what each run was computed from, batch.csv and batch.md."""
from __future__ import annotations

import csv
import io
import json
import logging
import math
from pathlib import Path

from usmforce.batch.sweep import Run, Sweep
from usmforce.files import atomic_write_text
from usmforce.reports.tables import markdown_table, mn

_LOG = logging.getLogger("usmforce.batch")

METRIC_COLUMNS = (("e_rms", "measured", "e_rms"), ("e_max", "measured", "e_max"), ("e_rms_true", "true", "e_rms"),
                  ("e_max_true", "true", "e_max"), ("u_rms", "effort", "u_rms"))

def first_difference(old, new, prefix=""):
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new)):
            d = first_difference(old.get(k), new.get(k), f"{prefix}.{k}" if prefix else k)
            if d:
                return d
        return None
    return None if old == new else f"{prefix}: {old!r} then, {new!r} now"


def input_files(sweep: Sweep) -> dict:
    """run id -> {file: sha256} of the files each run reads (usmforce.experiments.provenance.input_hashes), read
    once per sweep (kept on it: the batch records the hashes its bundle was made from) and once per distinct
    system, variant, controller FMU and parameter sets."""
    if sweep.inputs is None or any(run.id not in sweep.inputs for run in sweep.runs):
        from usmforce.experiments.provenance import input_hashes
        by_key, known = {}, dict(sweep.inputs or {})   # (the runs planned already: their plans' hashes)
        for run in sweep.runs:
            if run.id in known:
                continue
            sc = run.scenario
            key = (str(sc.system), sc.variant, str(sc.controller_fmu), json.dumps(sc.parameter_sets, sort_keys=True))
            if key not in by_key:
                by_key[key] = input_hashes(sc)
            known[run.id] = by_key[key]
        sweep.inputs = known
    return sweep.inputs


def run_inputs(run: Run, sweep: Sweep) -> dict:
    """What run.json records of a run's inputs: its axis values, scenario table and the files it reads."""
    return {"id": run.id, "axes": run.params, "scenario": json.loads(json.dumps(run.raw)),
            "files": input_files(sweep)[run.id]}


def changed_inputs(run: Run, sweep: Sweep, out: Path) -> str | None:
    """Why a finished run cannot be reused: its record (run.json) is missing, or records other inputs than the
    run's now (its axis values, scenario table, or the content of a file it reads: the first difference); None:
    the same inputs."""
    info = sweep.runs_dir(out) / run.id / "run.json"
    if not info.is_file():
        return "run.json, the record of its inputs, is missing"
    old = json.loads(info.read_text())
    if not isinstance(old.get("files"), dict):
        return "run.json records no hashes of its input files (written by an older usmforce)"
    new = run_inputs(run, sweep)
    for key in sorted(set(old["files"]) | set(new["files"])):
        was, now = old["files"].get(key), new["files"].get(key)
        if was != now:
            return f"{key} changed (sha256 {str(was)[:12]} then, {str(now)[:12]} now)"
    return first_difference({k: old.get(k) for k in ("axes", "scenario")}, {k: new[k] for k in ("axes", "scenario")})


def damaged(run_dir: Path) -> str | None:
    """Why a finished run's files cannot be used (None: they can): its metrics.json must be a JSON object with
    the measured e_rms and e_max as numbers, its run.json (if there) a JSON object."""
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
        measured = m.get("measured") if isinstance(m, dict) else None
        if not isinstance(measured, dict) or not all(
                isinstance(measured.get(k), (int, float)) and not isinstance(measured.get(k), bool)
                and math.isfinite(measured[k]) for k in ("e_rms", "e_max")):
            return "metrics.json holds no measured e_rms and e_max"
        if (run_dir / "run.json").is_file() and not isinstance(json.loads((run_dir / "run.json").read_text()), dict):
            return "run.json is not a JSON object"
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def run_state(run: Run, sweep: Sweep, out: Path) -> tuple:
    """(status, why) of a run in the results folder `out`: "done" (runs/<id>/ is whole and was computed from the
    run's inputs now), "failed" (runs/<id>.failed/error.json), "damaged" or "changed" (runs/<id>/ is there but
    cannot be used: why says why; both are computed again), or "missing"."""
    run_dir = sweep.runs_dir(out) / run.id
    if (run_dir / "metrics.json").is_file():
        why = damaged(run_dir)
        if why is not None:
            return "damaged", why
        why = changed_inputs(run, sweep, out)
        if why is None:
            return "done", None
    if (run_dir.with_name(f"{run.id}.failed") / "error.json").is_file():
        return "failed", None
    return ("changed", why) if (run_dir / "metrics.json").is_file() else ("missing", None)


def status(sweep: Sweep, out: Path) -> dict:
    """run id -> "done" | "failed" | "missing" (run_state; a damaged run and one computed from other inputs count
    as missing: they are computed again). Each damaged one gets a line naming its file, the changed ones one line
    saying how many and why."""
    st, changed = {}, []
    for run in sweep.runs:
        state, why = run_state(run, sweep, out)
        if state == "damaged":
            _LOG.warning("%s: damaged (%s): the run is computed again", sweep.runs_dir(out) / run.id / "metrics.json",
                         why)
        elif state == "changed":
            changed.append(f"{run.id}: {why}")
        st[run.id] = state if state in ("done", "failed") else "missing"
    if changed:
        _LOG.warning("%s: %d finished run%s computed from other inputs than now, computed again: %s", sweep.runs_dir(out),
                     len(changed), " was" if len(changed) == 1 else "s were",
                     "; ".join(changed[:3]) + (f"; and {len(changed) - 3} more" if len(changed) > 3 else ""))
    return st


def cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "+".join(map(str, v))
    return str(v)


def table_rows(sweep: Sweep, out: Path) -> list:
    runs_dir = sweep.runs_dir(out)
    rows = []
    for run in sweep.runs:
        row = {"id": run.id, "variant": run.variant, **{a.key: run.params[a.key] for a in sweep.axes}}
        mpath, epath = runs_dir / run.id / "metrics.json", runs_dir / f"{run.id}.failed" / "error.json"
        state = run_state(run, sweep, out)[0]
        if state == "done":
            m = json.loads(mpath.read_text())
            row["status"] = "done"
            for col, sec, key in METRIC_COLUMNS:
                row[col] = m.get(sec, {}).get(key)
            row["wall_s"] = m.get("wall_time_s")
            row["verdict"] = m.get("verdict", "")
            row["error"] = ""
        elif state == "failed":
            row["status"] = "failed"
            row["error"] = json.loads(epath.read_text()).get("error", "")
        else:
            row["status"] = "missing"
            row["error"] = ""
        rows.append(row)
    return rows


def write_tables(sweep: Sweep, out: Path) -> list:
    rows = table_rows(sweep, out)
    cols = ["id", "status", "variant"] + [a.key for a in sweep.axes if a.key != "variant"] + \
        [c for c, _, _ in METRIC_COLUMNS] + ["verdict", "wall_s", "error"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([cell(r.get(c)) if not isinstance(r.get(c), float) else repr(r[c]) for c in cols])
    atomic_write_text(Path(out) / "batch.csv", buf.getvalue())
    # batch.csv keeps SI (N, for programs); batch.md, for people, the forces in mN as every table of the project
    forces = {"e_rms", "e_max", "e_rms_true", "e_max_true"}
    units = {**{c: " [mN]" for c in forces}, "u_rms": " [V]", "wall_s": " [s]"}
    n_done = sum(r["status"] == "done" for r in rows)
    n_failed = sum(r["status"] == "failed" for r in rows)
    md = [f"# Batch {sweep.name}", "", sweep.description, "",
          f"Sweep file: `{sweep.path}`; {len(rows)} runs: {n_done} done, {n_failed} failed, "
          f"{len(rows) - n_done - n_failed} missing.", ""]
    md += markdown_table([c + units.get(c, "") for c in cols],
                         [[mn(r[c]) if c in forces and isinstance(r.get(c), float) else cell(r.get(c)) for c in cols]
                          for r in rows])
    atomic_write_text(Path(out) / "batch.md", "\n".join(md) + "\n")
    return rows

