"""Running scenarios and suites, writing results that survive later failures.

`run_scenario` writes, into its own folder: `timeseries.csv` (FMPy-style CSV: quoted header,
"time" first), `metrics.json` and `force.png`. The folder is written under a temporary name and
renamed when complete, so a folder that exists is whole. A run that fails writes what it has
(the rows computed before the failure and `error.json`) into `<name>.failed/` and raises
`RunError`; `<name>/` keeps the last successful result, and other runs' folders are never touched.

A suite (scenarios/suites/*.toml) is a list of runs, each a scenario overlay on the suite's base,
optionally tied to a row of one of the paper's tables; `includes` pulls in other suites. A run
with `variant = "*"` stands for one run per registered controller (`{variant}` in its id and
row is replaced), so a controller added to controller_fmu/ joins every such suite. It
writes every run, then `table.md` (the project's numbers beside the paper's) and `summary.json`.
"""
from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usmforce import paths
from usmforce.experiments import metrics as metrics_mod
from usmforce.experiments import paper
from usmforce.fmi.fmu import FmuError
from usmforce.cosim.master import SimulationError, simulate
from usmforce.experiments.scenario import (Scenario, ScenarioError, absolutize, load_toml, merge, dropout_steps, from_dict,
                       load_raw, resolve)
from usmforce.ssp.read import SspFolder, read_ssv
from usmforce.ssp import SspError
from usmforce.cosim.system import component_specs



class RunError(RuntimeError):
    """A run failed; its folder holds the partial result and error.json.

    `refused` is True when it failed before the first communication point (the set-up was refused:
    a wrong file, name or parameter value), False when it failed while simulating."""

    def __init__(self, message: str = "", refused: bool = False):
        super().__init__(message)
        self.refused = refused


@dataclass
class Outcome:
    scenario: Scenario
    folder: Path
    metrics: dict
    wall: float
    result: object = None     # the master's Result (names, data, meta)


def write_csv(path: Path, names, data) -> None:
    header = ",".join(f'"{n}"' for n in names)
    np.savetxt(path, data, delimiter=",", fmt="%.17g", header=header, comments="")


def read_csv(path: Path):
    """(names, data) of a CSV written by write_csv."""
    with open(path) as fh:
        names = [n.strip('"') for n in fh.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return names, data


def _overrides(sc: Scenario, folder: SspFolder, origins: dict | None = None) -> dict:
    """Parameter sets (in order), then the scenario's own overrides, per component.

    origins, if given, is filled with component -> {parameter: .ssv file} for error messages."""
    out = {}
    origins = {} if origins is None else origins
    for comp, names in sc.parameter_sets.items():
        for name in names:
            path = Path(name) if name.endswith(".ssv") else folder.root / "resources" / f"{name}.ssv"
            if not path.is_file():
                raise ScenarioError(f"{sc.path}: parameter set {name!r} for {comp!r}: no such .ssv ({path})")
            values = read_ssv(path)
            out.setdefault(comp, {}).update(values)
            origins.setdefault(comp, {}).update(dict.fromkeys(values, path))
    for comp, values in sc.overrides.items():
        out.setdefault(comp, {}).update(values)
        for name in values:
            origins.get(comp, {}).pop(name, None)
    return out


def scenario_specs(sc: Scenario, folder: SspFolder) -> list:
    """The master's ComponentSpecs of a scenario in an open SSP folder (their paths live as long as it)."""
    desc = folder.ssd(sc.variant if sc.controller_fmu is None else None)
    # a controller_fmu from elsewhere gets its own defaults, not the SSD variant's gain set
    origins = {}
    overrides = _overrides(sc, folder, origins)
    return component_specs(desc, overrides, controller_fmu=sc.controller_fmu,
                           keep_bindings=sc.controller_fmu is None, origins=origins)


def simulate_scenario(sc: Scenario, progress=None):
    """Run a scenario; returns the master's Result (raises SimulationError with partial rows)."""
    with SspFolder(sc.system) as folder:
        specs = scenario_specs(sc, folder)
        result = simulate(specs, sc.stop_time, sc.step_size, mode=sc.mode, record=sc.record, progress=progress,
                          **timing_options(sc, specs))
        result.meta["u_limit"] = u_limit(specs)
        from usmforce.experiments.provenance import components
        result.meta["components"] = components(specs)  # FMU hashes, resolved parameters, units (provenance)
        return result


def u_limit(specs) -> float:
    """The controller's actuator limit u_max [V]: as set, else its FMU's start value, else 10 V."""
    from usmforce.experiments.metrics import U_LIMIT
    from usmforce.cosim.system import model_variables
    for s in specs:
        if s.name == "controller":
            if "u_max" in s.parameters:
                return float(s.parameters["u_max"])
            v = model_variables(s.fmu).get("u_max")
            if v is not None and v.start is not None:
                return float(v.start)
    return U_LIMIT


def timing_options(sc: Scenario, specs) -> dict:
    """The master's timing options of a scenario: `command_delay` on every input wired to the
    controller's output u, `dropout` on every controller input wired to the plant (x, f)."""
    wired = [(s.name, inp, src, out) for s in specs for inp, src, out in s.inputs]
    delays = {f"{c}.{i}": sc.command_delay for c, i, src, out in wired
              if src == "controller" and out == "u"} if sc.command_delay else {}
    sensors = [f"{c}.{i}" for c, i, src, _ in wired if c == "controller" and src == "plant"]
    zero = {k: sensors for k in dropout_steps(sc)}
    return {"delays": delays, "zero_start": sc.zero_start, "zero_inputs": zero}


def run_scenario(sc: Scenario, out_dir: Path, progress=None) -> Outcome:
    out_dir = Path(out_dir)
    final = out_dir / sc.name
    failed = out_dir / f"{sc.name}.failed"
    tmp = out_dir / f".{sc.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    t0 = time.perf_counter()
    try:
        try:
            result = simulate_scenario(sc, progress)
        except SimulationError as exc:
            write_csv(tmp / "timeseries.csv", exc.result.names, exc.result.data)
            kept = f" ({len(exc.result.data)} rows kept in {failed})" if len(exc.result.data) else ""
            raise RunError(f"scenario {sc.name!r} ({sc.path}): {exc}{kept}", refused=not len(exc.result.data)) from None
        except (FmuError, SspError, ScenarioError, ValueError) as exc:
            raise RunError(f"scenario {sc.name!r} ({sc.path}): {exc}", refused=True) from None
        wall = time.perf_counter() - t0
        write_csv(tmp / "timeseries.csv", result.names, result.data)
        m = run_metrics(sc, result, wall)
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
        write_provenance(tmp, sc, result)
        from usmforce.reports.plots import contact_zoom, force_plot
        zoom = contact_zoom(m, sc.stop_time) if sc.settle_band is not None else None
        force_plot(result, tmp / "force.png", title=sc.name, window=sc.metrics_window, zoom=zoom)
    except RunError as exc:
        (tmp / "error.json").write_text(json.dumps({"scenario": sc.name, "error": str(exc)}, indent=2) + "\n")
        _replace(tmp, failed)
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _replace(tmp, final)
    shutil.rmtree(failed, ignore_errors=True)
    return Outcome(sc, final, m, wall, result)


def run_metrics(sc: Scenario, result, wall: float) -> dict:
    """metrics.json of a run: usmforce.experiments.metrics over the scenario's window, and the run's settings."""
    m = metrics_mod.compute(result, sc.metrics_window, sc.settle_band)
    m.update({"scenario": sc.name, "variant": sc.variant if sc.controller_fmu is None else str(sc.controller_fmu),
              "stop_time": sc.stop_time, "step_size": sc.step_size, "mode": sc.mode,
              "command_delay": sc.command_delay, "zero_start": sc.zero_start, "dropout": list(sc.dropout),
              "wall_time_s": wall,
              "real_time_factor": sc.stop_time / wall if wall > 0 else None})
    return m


def write_provenance(folder: Path, sc: Scenario, result, engine: str = "fmu") -> None:
    """provenance.json (versions, commit, FMU sha256s, resolved parameters, seeds, master options)
    and columns.json (unit of every CSV column) into a run's folder (usmforce.experiments.provenance)."""
    from usmforce.experiments import provenance
    doc = provenance.record(sc, result.meta, engine)
    (Path(folder) / "provenance.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    units = provenance.column_units(result.names, result.meta)
    (Path(folder) / "columns.json").write_text(json.dumps(
        {"file": "timeseries.csv", "columns": [{"name": n, "unit": units[n]} for n in result.names]}, indent=2) + "\n")


def _replace(tmp: Path, final: Path) -> None:
    old = final.with_name(f".{final.name}.old")
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


# -- suites ---------------------------------------------------------------------------------------
_SUITE_KEYS = {"title", "base", "paper_table", "runs", "includes", "description", "modes"}
MODE_SUFFIX = {"gauss-seidel": "", "jacobi": "_jacobi"}   # run id suffix per master order
_RUN_KEYS = {"id", "row"}


def _expand_variants(run: dict, where: str) -> list:
    """`variant = "*"`: one run per registered controller, `{variant}` filled in id and row."""
    if run.get("variant") != "*":
        return [run]
    from usmforce.controllers import LAWS
    if "{variant}" not in run["id"]:
        raise ScenarioError(f"{where}: a run with variant = \"*\" needs '{{variant}}' in its id")
    out = []
    for name in LAWS:
        r = dict(run, variant=name, id=run["id"].format(variant=name))
        if "row" in run:
            r["row"] = run["row"].format(variant=name)
        out.append(r)
    return out


def load_suite(name_or_path: str) -> list:
    """[(suite title, paper table, [(run id, row, Scenario)])] for the suite and its includes."""
    path = resolve(name_or_path, "suites").resolve()
    raw = load_toml(path)
    unknown = sorted(set(raw) - _SUITE_KEYS)
    if unknown:
        raise ScenarioError(f"{path}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(_SUITE_KEYS))}")
    out = []
    for inc in raw.get("includes", []):
        out += load_suite(str(path.parent / f"{inc}.toml"))
    if "runs" not in raw:
        return out
    base = load_raw(path.parent / raw["base"]) if "base" in raw else {"_file": str(path)}
    modes = raw.get("modes", [None])
    if modes != [None] and (not isinstance(modes, list) or not modes or any(m not in MODE_SUFFIX for m in modes)):
        raise ScenarioError(f"{path}: key 'modes': a list of {', '.join(map(repr, MODE_SUFFIX))}, got {modes!r}")
    runs = []
    for i, run in enumerate(raw["runs"]):
        where = f"{path}: runs[{i}]"
        if not isinstance(run, dict) or "id" not in run:
            raise ScenarioError(f"{where}: each run needs an 'id'")
        expanded = []
        for r in _expand_variants(run, where):
            for mode in modes:  # `modes`: every run once per master order, id suffixed (_jacobi)
                expanded.append(r if mode is None else dict(r, mode=mode, id=r["id"] + MODE_SUFFIX[mode]))
        for run in expanded:
            body = {k: v for k, v in run.items() if k not in _RUN_KEYS}
            absolutize(body, path)  # paths in a run are relative to the suite file
            merged = merge(base, body)
            merged["name"] = run["id"]
            merged["_file"] = str(path)  # errors and results name the suite, not its base
            runs.append((run["id"], run.get("row"), from_dict(merged, f"{where} (id {run['id']!r})")))
    out.append((raw.get("title", path.stem), raw.get("paper_table"), runs))
    return out


def run_suite(name_or_path: str, out_dir: Path | None = None, echo=print, workers: int | None = None,
              show=None) -> Path:
    """Run a suite into out_dir/<suite name>/: every run, then table.md, summary.json, overview.png.

    echo gets one line per finished run (a usmforce.progress.Reporter also draws the progress of the
    run in hand on a terminal); show gets the tables (default: echo). workers: run the runs in that
    many local worker processes (usmforce.batch.sweep's executor), with the same results as one at a time.
    Raises RunError after all runs if any failed (the table and summary are written first)."""
    show = show or echo
    parts = load_suite(name_or_path)
    suite_dir = (paths.results_dir() if out_dir is None else Path(out_dir)) / Path(name_or_path).stem
    suite_dir.mkdir(parents=True, exist_ok=True)
    flat = [(title, table, run_id, row, sc) for title, table, runs in parts for run_id, row, sc in runs]
    total = len(flat)
    results = {}                       # index -> (metrics, error)
    t_start = time.perf_counter()

    def report(i, metrics, wall, err):
        k = len(results)
        run_id = flat[i][2]
        eta = (time.perf_counter() - t_start) / k * (total - k)
        if err is None:
            m = metrics["measured"]
            echo(f"[{k}/{total}] {run_id:<28} e_rms {_mn(m['e_rms'])} mN  e_max {_mn(m['e_max'])} mN  "
                 f"({wall:.1f} s, ETA {eta:.0f} s)")
        else:
            echo(f"[{k}/{total}] {run_id:<28} FAILED: {err}")

    if workers:
        _suite_parallel(flat, suite_dir, workers, results, report, echo)
    else:
        draw = getattr(echo, "callback", None)
        for i, (_, _, run_id, _, sc) in enumerate(flat):
            try:
                o = run_scenario(sc, suite_dir, progress=draw(f"[{i + 1}/{total}] {run_id}") if draw else None)
                results[i] = (o.metrics, None)
                report(i, o.metrics, o.wall, None)
            except RunError as exc:
                results[i] = (None, str(exc))
                report(i, None, 0.0, str(exc))
    rows = [(title, table, run_id, row, sc, *results[i]) for i, (title, table, run_id, row, sc) in enumerate(flat)]
    failed = sum(1 for r in rows if r[5] is None)
    md = suite_table(rows)
    (suite_dir / "table.md").write_text(md)
    summary = [{"suite": t, "paper_table": tb, "id": i, "row": r, "metrics": m, "error": e}
               for t, tb, i, r, _, m, e in rows]
    (suite_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    from usmforce.reports.plots import suite_overview
    suite_overview(suite_dir, [(i, sc) for _, _, i, _, sc, m, _ in rows if m is not None], suite_dir / "overview.png")
    show(md)
    echo(f"{total - failed} of {total} runs done, {failed} failed; results in {suite_dir}")
    if failed:
        raise RunError(f"{failed} of {total} runs failed (see the table and each run's error.json)")
    return suite_dir


def _suite_parallel(flat, suite_dir: Path, workers: int, results: dict, report, echo) -> None:
    """The suite's runs through usmforce.batch.sweep's local executor; each finished run is written at once,
    as run_scenario writes it (folder renamed into place; a failed run into <id>.failed/)."""
    from usmforce.api import _scenario_table
    from usmforce.batch.sweep import LocalExecutor, _write_folder, task_fmu
    items = []
    for i, (_, _, run_id, _, sc) in enumerate(flat):
        table = _scenario_table(sc)
        if from_dict(json.loads(json.dumps(table)), f"run {run_id}", name=run_id) != sc:  # pragma: no cover
            raise RuntimeError(f"run {run_id}: its scenario does not survive the trip to a worker")
        items.append((i, (run_id, table)))
    ex = LocalExecutor(workers, None)
    echo(f"  on {ex.description}")
    try:
        for i, res, err in ex.imap(task_fmu, items):
            run_id = flat[i][2]
            if err is None and not res["ok"]:
                err = res["error"]
            files = dict(res["files"]) if res is not None else {}
            if err is None:
                _write_folder(suite_dir, run_id, files)
                shutil.rmtree(suite_dir / f"{run_id}.failed", ignore_errors=True)
                results[i] = (res["metrics"], None)
                report(i, res["metrics"], res["wall_s"], None)
            else:
                files["error.json"] = (json.dumps({"scenario": run_id, "error": err}, indent=2) + "\n").encode()
                _write_folder(suite_dir, f"{run_id}.failed", files)
                results[i] = (None, err)
                report(i, None, 0.0, err)
    finally:
        ex.close()


# -- suite tables: mN, three significant figures, controllers x frequencies, the paper beside -------
MODE_LABEL = {"gauss-seidel": "GS", "jacobi": "Jacobi"}


def _mn(v) -> str:
    """A force in N as mN with three significant figures (100 mN and more: whole mN)."""
    if v is None:
        return "-"
    x = v * 1e3
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:#.3g}"


def _paper_mn(v) -> str:
    return "-" if v is None else f"{v * 1e3:.3g}"


def _hz(f) -> str:
    return f"{f:g}"


def _base_id(run_id: str, mode: str) -> str:
    suffix = MODE_SUFFIX.get(mode, "")
    return run_id[:-len(suffix)] if suffix and run_id.endswith(suffix) else run_id


def suite_table(rows) -> str:
    """The suite's tables as markdown (rows: (title, paper table, id, row, Scenario, metrics|None, error|None)).

    Per part of the suite: a tracking table, one line per row label (the paper table's row, e.g.
    the controller; else the run id without its master-order suffix), columns e_rms and e_max [mN]
    for each master order over the part's reference frequencies, the paper's values beside; runs
    with a settle band (contact, Fig. 7) go to a contact table instead: overshoot [mN] and settling
    time [s] per master order. "failed" marks a failed run, "-" a combination not run."""
    parts = {}
    for title, table, run_id, row, sc, m, err in rows:
        parts.setdefault(title, (table, []))[1].append((run_id, row, sc, m, err))
    out = []
    for title, (table, runs) in parts.items():
        out += ["", f"### {title}", ""]
        tracking = [r for r in runs if r[2].settle_band is None]
        contact = [r for r in runs if r[2].settle_band is not None]
        if tracking:
            out += _tracking_table(table, tracking)
        if contact:
            if tracking:
                out.append("")
            out += _contact_table(contact)
    return "\n".join(out).lstrip() + "\n"


def _by_variant(runs) -> bool:
    """No paper rows, and one run id per controller: the controller names the row."""
    if any(row is not None for _, row, _, _, _ in runs):
        return False
    pairs = {(_base_id(run_id, sc.mode), sc.variant if sc.controller_fmu is None else None) for run_id, _, sc, _, _ in runs}
    ids, variants = {i for i, _ in pairs}, {v for _, v in pairs}
    return None not in variants and len(ids) == len(variants) == len(pairs)


def _layout(runs):
    labels, modes, freqs, cells = [], [], [], {}
    variant_rows = _by_variant(runs)
    for run_id, row, sc, m, err in runs:
        label = row or (sc.variant if variant_rows else _base_id(run_id, sc.mode))
        f = sc.overrides.get("reference", {}).get("frequency")
        for lst, v in ((labels, label), (modes, sc.mode), (freqs, f)):
            if v not in lst:
                lst.append(v)
        cells[(label, sc.mode, f)] = (m, err)
    modes.sort(key=lambda md: list(MODE_LABEL).index(md) if md in MODE_LABEL else 99)
    if all(f is not None for f in freqs):
        freqs.sort()
    return labels, modes, freqs, cells


def _first_col(runs) -> str:
    rows_are_variants = all(row is not None and row == sc.variant for _, row, sc, _, _ in runs)
    return "controller" if rows_are_variants or _by_variant(runs) else "run"


def _tracking_table(table, runs) -> list:
    labels, modes, freqs, cells = _layout(runs)
    order = list({"table1": paper.TABLE1, "table2": paper.TABLE2}.get(table or "", {}))
    labels.sort(key=lambda lab: order.index(lab) if lab in order else len(order))   # the paper's row order
    fr = " / ".join(f"{_hz(f)}" for f in freqs if f is not None)
    span = f" {fr} Hz" if fr and len(freqs) > 1 else (f" {fr} Hz" if fr else "")
    has_paper = bool(table) and any(paper.lookup(table, lab, "e_rms", f) is not None for lab in labels for f in freqs)
    head = [_first_col(runs)]
    for metric in ("e_rms", "e_max"):
        head += [f"{metric} {MODE_LABEL.get(md, md)}{span} [mN]" for md in modes]
        if has_paper:
            head.append("paper")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lab in labels:
        cols = [lab]
        for metric in ("e_rms", "e_max"):
            cols += _per_mode(cells, lab, modes, freqs, lambda m: _mn(m["measured"][metric]))
            if has_paper:
                pv = [paper.lookup(table, lab, metric, f) for f in freqs]
                cols.append("-" if all(v is None for v in pv) else " / ".join(_paper_mn(v) for v in pv))
        lines.append("| " + " | ".join(cols) + " |")
    return lines


def _contact_table(runs) -> list:
    labels, modes, freqs, cells = _layout(runs)
    band = runs[0][2].settle_band
    head = [_first_col(runs)]
    head += [f"overshoot {MODE_LABEL.get(md, md)} [mN]" for md in modes]
    head += [f"settling time {MODE_LABEL.get(md, md)} [s] (band +/-{_mn(band)} mN)" for md in modes]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lab in labels:
        cols = [lab]
        cols += _per_mode(cells, lab, modes, freqs, _overshoot_cell)
        cols += _per_mode(cells, lab, modes, freqs, _settling_cell)
        lines.append("| " + " | ".join(cols) + " |")
    return lines


def _per_mode(cells, lab, modes, freqs, fmt) -> list:
    """One table cell per master order: fmt(metrics) for each frequency joined by ' / ', "failed"
    for a failed run, "-" for a combination not run."""
    out = []
    for md in modes:
        vals = []
        for f in freqs:
            m, err = cells.get((lab, md, f), (None, None))
            vals.append("failed" if err is not None else "-" if m is None else fmt(m))
        out.append(" / ".join(vals))
    return out


def _overshoot_cell(m) -> str:
    c = m.get("contact")
    if c is None:
        return "-"
    return "no contact" if c.get("contact_time") is None else _mn(c["overshoot"])


def _settling_cell(m) -> str:
    c = m.get("contact")
    if c is None:
        return "-"
    return "not settled" if c.get("settling_time") is None else f"{c['settling_time']:.3f}"
