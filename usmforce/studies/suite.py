"""Suites: named lists of runs (scenarios/suites/*.toml), run one by one or in parallel, and their tables.

A suite is a list of runs, each a scenario overlay on the suite's base, optionally tied to a row of
one of the paper's tables; `includes` pulls in other suites; `modes` runs every run once per master
order (ids suffixed `_jacobi`); `seeds` runs every run once per noise seed (the plant's `seed`, ids
suffixed `_seed<n>`), and the tables then give each cell as the mean and the standard deviation over
the seeds. A run with `variant = "*"` stands for one run per registered
controller (`{variant}` in its id and row is replaced), so a controller added to controller_fmu/
joins every such suite. `run_suite` writes every run (as `usmforce.experiments.run.run_scenario`
does), then `table.md` (the project's numbers beside the paper's), `summary.json` and one figure per
part (`table2.png`, `fig7.png`, ...; usmforce.reports.suite_figures).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from usmforce import paths
from usmforce.errors import unknown_keys
from usmforce.experiments import paper
from usmforce.studies import observations
from usmforce.experiments.run import RunError, read_run
from usmforce.experiments.scenario import ScenarioError, absolutize, base_path, from_dict, load_raw, load_toml, merge, resolve, to_table, with_flavour
from usmforce.batch.sweep import Run, Sweep
from usmforce.files import atomic_write_text, results_lock
from usmforce.reports.tables import MODE_LABEL, MODE_SUFFIX, markdown_table, mn

_SUITE_KEYS = {"title", "base", "paper_table", "runs", "includes", "description", "modes", "seeds"}
_SEED_SUFFIX = re.compile(r"_seed\d+$")
_RUN_KEYS = {"id", "row"}


def _expand_variants(run: dict, where: str) -> list:
    """`variant = "*"`: one run per registered controller, `{variant}` filled in id, row and the names of
    its parameter sets (a per-controller gain overlay)."""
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
        if isinstance(run.get("parameter_sets"), dict):
            r["parameter_sets"] = {comp: [n.replace("{variant}", name) if isinstance(n, str) else n for n in names]
                                   if isinstance(names, list) else names for comp, names in run["parameter_sets"].items()}
        out.append(r)
    return out


def load_suite(name_or_path: str, flavour: str | None = None) -> list:
    """[(suite title, paper table, [(run id, row, Scenario)])] for the suite and its includes."""
    path = resolve(name_or_path, "suites").resolve()
    raw = load_toml(path)
    unknown = sorted(set(raw) - _SUITE_KEYS)
    if unknown:
        raise ScenarioError(f"{path}: {unknown_keys(unknown, _SUITE_KEYS)}")
    out = []
    for inc in raw.get("includes", []):
        out += load_suite(str(path.parent / f"{inc}.toml"), flavour)
    if "runs" not in raw:
        return out
    base = load_raw(base_path(path, raw["base"])) if "base" in raw else {"_file": str(path)}
    modes = raw.get("modes", [None])
    if modes != [None] and (not isinstance(modes, list) or not modes or any(m not in MODE_SUFFIX for m in modes)):
        raise ScenarioError(f"{path}: key 'modes': a list of {', '.join(map(repr, MODE_SUFFIX))}, got {modes!r}")
    seeds = raw.get("seeds", [None])
    if seeds != [None] and (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
                            or any(type(n) is not int or n < 0 for n in seeds)):
        raise ScenarioError(f"{path}: key 'seeds': a list of distinct non-negative integers (the plant's noise "
                            f"seeds), got {seeds!r}")
    runs = []
    for i, run in enumerate(raw["runs"]):
        where = f"{path}: runs[{i}]"
        if not isinstance(run, dict) or "id" not in run:
            raise ScenarioError(f"{where}: each run needs an 'id'")
        paths.check_name(run["id"].replace("{variant}", "x") if isinstance(run["id"], str) else run["id"],
                         f"{where}: key 'id'")
        expanded = []
        for r in _expand_variants(run, where):
            for seed in seeds:  # `seeds`: every run once per noise seed, id suffixed (_seed3)
                rs = r if seed is None else dict(r, id=f"{r['id']}_seed{seed}",
                                                 plant={**r.get("plant", {}), "seed": seed})
                for mode in modes:  # `modes`: every run once per master order, id suffixed (_jacobi)
                    expanded.append(rs if mode is None else dict(rs, mode=mode, id=rs["id"] + MODE_SUFFIX[mode]))
        for run in expanded:
            body = {k: v for k, v in run.items() if k not in _RUN_KEYS}
            absolutize(body, path)  # paths in a run are relative to the suite file
            merged = merge(base, body)
            merged["name"] = run["id"]
            merged["_file"] = str(path)  # errors and results name the suite, not its base
            merged = with_flavour(merged, flavour, f"{where} (id {run['id']!r})")
            runs.append((run["id"], run.get("row"), from_dict(merged, f"{where} (id {run['id']!r})")))
    out.append((raw.get("title", path.stem), raw.get("paper_table"), runs))
    return out


def suite_sweep(parts: list, path, name: str) -> Sweep:
    """A suite's runs as the batch runner runs them (usmforce.batch.runner.execute): each run's folder directly
    in the suite's folder (<suite>/<run id>/), its inputs recorded in run.json, so that a suite resumes as a batch
    does. Raises ScenarioError for two runs of one id."""
    runs, seen = [], {}
    for title, _, part in parts:
        for run_id, _, sc in part:
            if run_id in seen:
                raise ScenarioError(f"{path}: run id {run_id!r} appears twice (in {seen[run_id]!r} and {title!r}); "
                                    f"the ids of a suite and its includes must differ")
            seen[run_id] = title
            table = to_table(sc)
            if from_dict(json.loads(json.dumps(table)), f"run {run_id}", name=run_id) != sc:  # pragma: no cover
                raise RuntimeError(f"run {run_id}: its scenario does not survive the trip to a worker")
            runs.append(Run(run_id, {}, table, sc))
    return Sweep(Path(path), name, "", [], runs, runs_folder="")


def run_suite(name_or_path: str, out_dir: Path | None = None, echo=print, workers: int | None = None,
              show=None, flavour: str | None = None) -> Path:
    """Run a suite into out_dir/<suite name>/: every run not already done there, then table.md, summary.json
    and its figures.

    The runs go through the batch runner (usmforce.batch.runner.execute; local worker processes, `workers` of
    them, default one per core), each finished run written at once with the record of its inputs (run.json):
    the same command after Ctrl-C, a crash or an edited input runs only the runs not done from the inputs of
    now. echo gets one line per finished run; show gets the tables (default: echo). flavour: the FMUs
    ("python", "native", "auto"; None: as the suite says). Raises RunError after all runs if any failed (the
    table and summary are written first); an interrupted suite writes its table marked incomplete."""
    parts = load_suite(name_or_path, flavour)
    name = paths.check_name(Path(name_or_path).stem, f"suite {name_or_path}")
    out = paths.results_dir() if out_dir is None else Path(out_dir)
    sweep = suite_sweep(parts, resolve(name_or_path, "suites"), name)
    with results_lock(out, name, f"usmforce suite {name}"), results_lock(out / name, None, f"usmforce suite {name}"):
        return _run_locked(parts, sweep, out / name, echo, workers, show or echo)


SUMMARIES = ("table.md", "summary.json", "observations.md")   # what a suite writes beside its runs' folders
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")                     # its figures (`usmforce plot` draws them again)


def _run_locked(parts, sweep: Sweep, suite_dir: Path, echo, workers, show) -> Path:
    from usmforce.batch.runner import execute
    started, complete = [], False

    def start():   # the inputs passed their checks: the summaries and figures of an earlier run go
        for path in suite_dir.glob("*"):
            if (path.name in SUMMARIES or path.suffix in FIGURE_SUFFIXES) and path.is_file() and not path.is_symlink():
                path.unlink()
        started.append(True)
    try:
        execute(sweep, suite_dir, workers, None, echo, what="suite", on_start=start)
        complete = True
    finally:
        if started:   # (a refused input leaves an earlier run's summaries as they were)
            rows = collect(parts, sweep, suite_dir)
            _write_summary(rows, suite_dir, complete)
    for path in write_figures(suite_dir, rows):
        echo(f"  figure {path}")
    md = (suite_dir / "table.md").read_text()
    show(md)
    failed = sum(1 for r in rows if r[5] is None)
    total = len(rows)
    echo(f"{total - failed} of {total} runs done, {failed} failed; results in {suite_dir}")
    if failed:
        raise RunError(f"{failed} of {total} runs failed (see the table and each run's error.json)")
    return suite_dir


def collect(parts, sweep: Sweep, suite_dir: Path) -> list:
    """The suite's rows (title, paper table, id, row, Scenario, metrics|None, error|None) as its folder holds
    them now: a done run's metrics.json, a failed run's error, NOT_RUN for a run not (yet) run."""
    from usmforce.batch.results import run_state
    by_id = {r.id: r for r in sweep.runs}
    rows = []
    for title, table, runs in parts:
        for run_id, row, sc in runs:
            state = run_state(by_id[run_id], sweep, suite_dir)[0]
            m, err = None, NOT_RUN
            if state == "done":
                m, err = json.loads((suite_dir / run_id / "metrics.json").read_text()), None
            elif state == "failed":
                err = json.loads((suite_dir / f"{run_id}.failed" / "error.json").read_text()).get("error") or "failed"
            rows.append((title, table, run_id, row, sc, m, err))
    return rows


NOT_RUN = "not run"


def _write_summary(rows, suite_dir: Path, complete: bool) -> None:
    """table.md (with observations.md's text), observations.md and summary.json of the rows; a suite stopped before
    its end says so at the top of table.md, its runs not run left out of the tables."""
    ran = [r for r in rows if r[6] != NOT_RUN]
    md = suite_table(ran) if ran else ""
    cells = observations.Cells(suite_dir, ran)
    observed = observations.observe(cells) if ran else []
    if observed:  # the paper's observations the suite's runs allow (Tables I-III)
        obs_md = observations.render(observed, observations.composition(cells))
        atomic_write_text(suite_dir / "observations.md", obs_md)
        md += "\n" + obs_md
    if not complete:
        md = (f"**Incomplete:** the suite stopped after {len(ran)} of {len(rows)} runs; the runs not run are left out "
              f"below. The same command runs the rest.\n\n" + md)
    atomic_write_text(suite_dir / "table.md", md)
    summary = [{"suite": t, "paper_table": tb, "id": i, "row": r, "metrics": m, "error": e}
               for t, tb, i, r, _, m, e in rows]
    atomic_write_text(suite_dir / "summary.json", json.dumps(summary, indent=2) + "\n")


# -- suite figures: one per part, laid out as its table ------------------------------------------------
def figure_parts(suite_dir: Path, rows) -> list:
    """The figures of a suite's rows ((title, paper table, id, row, Scenario, metrics|None, error|None)) as
    usmforce.reports.suite_figures Parts: one per part, its rows and columns as in the part's table, each
    cell the first noise seed's run in every master order (failed runs are left out)."""
    from usmforce.reports.suite_figures import Panel, Part
    parts, names = [], set()
    for title, (table, runs) in _by_part(rows).items():
        labels, modes, freqs, _ = _layout(runs, table)
        label_of = _labeller(runs)
        panels, flavours = {}, set()
        first = first_seed_runs([(run_id, row, m, sc) for run_id, row, sc, m, err in runs])
        for run_id, row, m, sc in first:
            if m is None:
                continue
            key = (label_of(run_id, row, sc), _column(sc.overrides.get("reference", {}).get("frequency"), freqs))
            panels.setdefault(key, Panel({})).runs[sc.mode] = read_run(suite_dir / run_id)
            flavours.add(m.get("flavour", "(not recorded)"))
        sc0 = runs[0][2]
        name = table or _base_id(runs[0][0], sc0.mode).split("_")[0]
        while name in names:
            name += "_"
        names.add(name)
        n_seeds = len({_SEED_SUFFIX.search(r[0]).group(0) for r in runs if _SEED_SUFFIX.search(r[0])})
        seed = sc0.overrides.get("plant", {}).get("seed")
        note = (f"noise seed {seed:g}, the first of {n_seeds} (the tables give mean and spread)" if n_seeds > 1 else
                f"noise seed {seed:g}" if seed is not None else "the plant's noise seed")
        kind = "contact" if sc0.settle_band is not None else "tracking"
        parts.append(Part(title, name, kind, labels, [_column(f, freqs) for f in freqs], panels,
                          f"{note}; {', '.join(sorted(flavours))} FMUs",
                          {"window": tuple(sc0.metrics_window), "band": sc0.settle_band}))
    return parts


def write_figures(suite_dir: Path, rows, fmt: str = "png") -> list:
    """Every part's figure (figure_parts) and, for a suite with Table II runs at 0.5 Hz, the README's
    picture table2_0.5Hz; returns the paths written."""
    from usmforce.errors import MissingDataError
    from usmforce.reports.plots import table2_figure
    from usmforce.reports.suite_figures import draw
    written = [draw(part, suite_dir, fmt) for part in figure_parts(suite_dir, rows) if part.panels]
    if any(table == "table2" for _, table, *_ in rows):
        try:
            written.append(table2_figure(suite_dir, suite_dir / f"table2_0.5Hz.{fmt}"))
        except MissingDataError:   # the suite's Table II has no 0.5 Hz run
            pass
    return written


def plot_suite(suite_dir: Path, fmt: str = "png", suite: str | None = None) -> list:
    """Draw a suite's figures again from its results folder (`usmforce plot`), e.g. as SVG or PDF: the runs
    as the suite file names them (`suite`, default: the folder's name, as run_suite names the folder), each
    run's metrics.json; runs not in the folder are left out."""
    from usmforce.errors import MissingDataError
    suite_dir = Path(suite_dir)
    name = suite or suite_dir.name
    try:
        parts = load_suite(name)
    except ScenarioError as exc:
        raise MissingDataError(f"{suite_dir}: its suite {name!r} cannot be read ({exc}); name the suite file "
                               f"with --suite") from None
    rows = []
    for title, table, runs in parts:
        for run_id, row, sc in runs:
            metrics = suite_dir / run_id / "metrics.json"
            m = json.loads(metrics.read_text()) if metrics.is_file() else None
            rows.append((title, table, run_id, row, sc, m, None if m else "not in the folder"))
    if not any(r[5] for r in rows):
        raise MissingDataError(f"{suite_dir}: no run of suite {name!r} in it; run `usmforce suite {name}` first")
    return write_figures(suite_dir, rows, fmt)


# -- suite tables: mN, three significant figures, controllers x frequencies, the paper beside -------
def _paper_mn(v) -> str:
    return "-" if v is None else f"{v * 1e3:.3g}"


def _hz(f) -> str:
    return f"{f:g}"


def _base_id(run_id: str, mode: str) -> str:
    """The run id without its master-order and seed suffixes: the runs of one table cell share it."""
    suffix = MODE_SUFFIX.get(mode, "")
    run_id = run_id[:-len(suffix)] if suffix and run_id.endswith(suffix) else run_id
    return _SEED_SUFFIX.sub("", run_id)


def first_seed_runs(rows):
    """The rows of the first noise seed of each cell (all rows when the suite has no seeds): the runs
    a figure draws, one per cell. A row starts with its run id and ends with its Scenario."""
    seen, out = set(), []
    for row in rows:
        run_id, sc = row[0], row[-1]
        key = (_base_id(run_id, sc.mode), sc.mode)
        if key not in seen:
            seen.add(key)
            out.append(row)
    return out


def suite_table(rows) -> str:
    """The suite's tables as markdown (rows: (title, paper table, id, row, Scenario, metrics|None, error|None)).

    Per part of the suite: a tracking table, one line per row label (the paper table's row, e.g.
    the controller; else the run id without its master-order suffix), columns e_rms and e_max [mN]
    for each master order over the part's reference frequencies, the paper's values beside; runs
    with a settle band (contact, Fig. 7) go to a contact table instead: overshoot [mN] and settling
    time [s] per master order. "failed" marks a failed run, "-" a combination not run."""
    out = []
    for title, (table, runs) in _by_part(rows).items():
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


def _by_part(rows) -> dict:
    """A suite's rows by part: title -> (paper table, [(id, row, Scenario, metrics|None, error|None)])."""
    parts = {}
    for title, table, run_id, row, sc, m, err in rows:
        parts.setdefault(title, (table, []))[1].append((run_id, row, sc, m, err))
    return parts


def _column(f, freqs) -> str:
    """A figure column's label: the reference frequency, or "" when the part has one (or none)."""
    return "" if f is None or len(freqs) == 1 else f"{_hz(f)} Hz"


def _by_variant(runs) -> bool:
    """No paper rows, and one run id per controller: the controller names the row."""
    if any(row is not None for _, row, _, _, _ in runs):
        return False
    pairs = {(_base_id(run_id, sc.mode), sc.variant if sc.controller_fmu is None else None) for run_id, _, sc, _, _ in runs}
    ids, variants = {i for i, _ in pairs}, {v for _, v in pairs}
    return None not in variants and len(ids) == len(variants) == len(pairs)


def _labeller(runs):
    """label(run id, row, Scenario): a run's row label in its part's table and figure: the paper table's row, else
    the controller (a part of one run per controller), else the run id without its order and seed suffixes."""
    variant_rows = _by_variant(runs)
    return lambda run_id, row, sc: row or (sc.variant if variant_rows else _base_id(run_id, sc.mode))


def _layout(runs, table: str | None = None):
    """(row labels, modes, frequencies, cells) of a part; with `table`, the labels in the paper table's row order."""
    labels, modes, freqs, cells = [], [], [], {}
    label_of = _labeller(runs)
    for run_id, row, sc, m, err in runs:
        label = label_of(run_id, row, sc)
        f = sc.overrides.get("reference", {}).get("frequency")
        for lst, v in ((labels, label), (modes, sc.mode), (freqs, f)):
            if v not in lst:
                lst.append(v)
        cells.setdefault((label, sc.mode, f), []).append((m, err))
    modes.sort(key=lambda md: list(MODE_LABEL).index(md) if md in MODE_LABEL else 99)
    if all(f is not None for f in freqs):
        freqs.sort()
    order = list({"table1": paper.TABLE1, "table2": paper.TABLE2}.get(table or "", {}))
    labels.sort(key=lambda lab: order.index(lab) if lab in order else len(order))   # the paper's row order
    return labels, modes, freqs, cells


def _first_col(runs) -> str:
    rows_are_variants = all(row is not None and row == sc.variant for _, row, sc, _, _ in runs)
    return "controller" if rows_are_variants or _by_variant(runs) else "run"


def _tracking_table(table, runs) -> list:
    labels, modes, freqs, cells = _layout(runs, table)
    fr = " / ".join(f"{_hz(f)}" for f in freqs if f is not None)
    span = f" {fr} Hz" if fr and len(freqs) > 1 else (f" {fr} Hz" if fr else "")
    has_paper = bool(table) and any(paper.lookup(table, lab, "e_rms", f) is not None for lab in labels for f in freqs)
    head = [_first_col(runs)]
    for metric in ("e_rms", "e_max"):
        head += [f"{metric} {MODE_LABEL.get(md, md)}{span} [mN]" for md in modes]
        if has_paper:
            head.append("paper")
    body = []
    for lab in labels:
        cols = [lab]
        for metric in ("e_rms", "e_max"):
            cols += _per_mode(cells, lab, modes, freqs, lambda m, metric=metric: m["measured"][metric])
            if has_paper:
                pv = [paper.lookup(table, lab, metric, f) for f in freqs]
                cols.append("-" if all(v is None for v in pv) else " / ".join(_paper_mn(v) for v in pv))
        body.append(cols)
    return markdown_table(head, body)


def _contact_table(runs) -> list:
    labels, modes, freqs, cells = _layout(runs)
    band = runs[0][2].settle_band
    head = [_first_col(runs)]
    head += [f"overshoot {MODE_LABEL.get(md, md)} [mN]" for md in modes]
    head += [f"settling time {MODE_LABEL.get(md, md)} [s] (band +/-{mn(band)} mN)" for md in modes]
    body = [[lab] + _per_mode(cells, lab, modes, freqs, _overshoot_cell)
            + _per_mode(cells, lab, modes, freqs, _settling_cell, lambda v: f"{v:.3f}") for lab in labels]
    return markdown_table(head, body)


def _per_mode(cells, lab, modes, freqs, value, fmt=mn) -> list:
    """One table cell per master order, the frequencies joined by ' / '. value(metrics) is a number (or
    a word such as "no contact"); over several seeds a cell is fmt(mean)±fmt(standard deviation).
    "failed" marks a failed run (with the count if only some seeds failed), "-" a combination not run."""
    out = []
    for md in modes:
        out.append(" / ".join(_cell(cells.get((lab, md, f), []), value, fmt) for f in freqs))
    return out


def _cell(runs, value, fmt) -> str:
    if not runs:
        return "-"
    failed = sum(1 for _, err in runs if err is not None)
    if failed:
        return "failed" if failed == len(runs) else f"failed ({failed} of {len(runs)})"
    vals = [value(m) for m, _ in runs]
    words = [v for v in vals if isinstance(v, str)]
    if words:
        return words[0] if len(words) == len(vals) and len(set(words)) == 1 else " ".join(sorted(set(words))) + " (some)"
    if len(vals) == 1:
        return fmt(vals[0])
    mean, sd = observations.stats(vals)
    text = fmt(mean)
    decimals = len(text.split(".")[1]) if "." in text else 0   # the spread to the mean's last digit
    return f"{text}±{float(fmt(sd)):.{decimals}f}"


def _overshoot_cell(m):
    c = m.get("contact")
    if c is None:
        return "-"
    return "no contact" if c.get("contact_time") is None else c["overshoot"]


def _settling_cell(m):
    c = m.get("contact")
    if c is None:
        return "-"
    return "not settled" if c.get("settling_time") is None else c["settling_time"]
