"""`usmforce compare`: controllers side by side on the paper's Table II scenarios, beside the paper's numbers.

The controllers are registered laws (BCITSMC, ...: with a named gain set, by default the paper set of
scenarios/tuned/paper/, as `make run` uses) and/or controller FMUs from anywhere (with their own default
parameters). `run_compare` writes a suite file, `compare.toml`, into the results folder (Table II's runs, one row per
controller: the scenario base, both master orders, five noise seeds; docs/scenarios.md gives the suite format) and
runs it as `usmforce suite` does, so the folder is a suite's: per run its time series and metrics, `table.md` with
the paper's values beside the registered laws' rows, `summary.json`, and `compare.png`, the measured e_rms
(mean ± sd over the seeds) per controller and frequency in each master order with the paper's values as marks.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from usmforce import paths
from usmforce.experiments import paper
from usmforce.experiments.scenario import ScenarioError
from usmforce.reports.tables import MODE_LABEL, MODE_SUFFIX

GAIN_SETS = ("paper", "defaults")   # the registered laws' gains: scenarios/tuned/paper/, or the FMUs' own
MODES = ("gauss-seidel", "jacobi")
SEEDS = (0, 1, 2, 3, 4)


def controllers_of(specs: list, gains: str = "paper", ports: dict | None = None) -> list:
    """[(label, run overlay)] of the command line's controllers: a registered law's name, or a controller FMU's path
    (label: its file name without .fmu; `ports`, the scenario key, applied to each FMU). ScenarioError for anything
    else, an unknown gain set or two of one label."""
    from usmforce.studies.robust import controller_overlay
    if gains not in GAIN_SETS:
        raise ScenarioError(f"--gains {gains!r}: use one of {', '.join(GAIN_SETS)}")
    if not specs:
        raise ScenarioError("name the controllers to compare: registered laws (e.g. BCITSMC) and/or controller FMUs")
    out = [controller_overlay(s, None if gains == "defaults" else gains) for s in specs]
    if ports:
        if not any("controller_fmu" in overlay for _, overlay in out):
            raise ScenarioError("--ports maps a controller FMU's own names: name a controller FMU too")
        out = [(label, dict(overlay, ports=dict(ports)) if "controller_fmu" in overlay else overlay)
               for label, overlay in out]
    labels = [label for label, _ in out]
    twice = sorted({lab for lab in labels if labels.count(lab) > 1})
    if twice:
        raise ScenarioError(f"two controllers named {twice[0]!r}: rename one of the FMU files")
    return out


def _toml(value) -> str:
    """The TOML of a string, number, list or table of them (JSON's string escapes are TOML's)."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value)


def _run_id(label: str, freq: float) -> str:
    return f"{label}_{freq:g}Hz"


def suite_text(controllers: list) -> str:
    """The suite file: Table II's scenarios (paper.FREQUENCIES) for every controller, both orders, SEEDS."""
    lines = [f"title = {_toml('Comparison on the Table II scenarios: ' + ', '.join(lab for lab, _ in controllers))}",
             f"base = {_toml(str(paths.shipped_scenarios() / 'paper' / 'base.toml'))}",
             f"modes = {_toml(list(MODES))}", f"seeds = {_toml(list(SEEDS))}", 'paper_table = "table2"', ""]
    for label, overlay in controllers:
        for freq in paper.FREQUENCIES:
            lines += ["[[runs]]", f"id = {_toml(_run_id(label, freq))}", f"row = {_toml(label)}"]
            lines += [f"{k} = {_toml(v)}" for k, v in overlay.items()]
            lines += [f"reference = {_toml({'frequency': freq})}", ""]
    return "\n".join(lines)


def cells(summary: list, controllers: list) -> dict:
    """(label, mode, frequency) -> [measured e_rms of each seed] from a comparison's summary.json entries."""
    base = {_run_id(label, f): (label, f) for label, _ in controllers for f in paper.FREQUENCIES}
    suffix = {v: k for k, v in MODE_SUFFIX.items() if v}
    out = {}
    for entry in summary:
        found = re.fullmatch(r"(.*?)(_seed\d+)?(_jacobi)?", entry["id"])
        key = base.get(found.group(1))
        if key is None or entry.get("metrics") is None:
            continue
        mode = suffix.get(found.group(3) or "", "gauss-seidel")
        out.setdefault((key[0], mode, key[1]), []).append(entry["metrics"]["measured"]["e_rms"])
    return out


def figure(found: dict, controllers: list, title: str):
    """One panel per master order: e_rms [mN], mean ± sd over the seeds, per controller at each frequency; the
    paper's Table II value of a registered law as an open mark of the same colour."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    labels = [lab for lab, _ in controllers]
    fig, axes = plt.subplots(1, len(MODES), figsize=(5.2 * len(MODES), 3.8), sharey=True, squeeze=False)
    width = 0.8 / max(len(labels), 1)
    x0 = np.arange(len(paper.FREQUENCIES))
    for ax, mode in zip(axes[0], MODES):
        for i, lab in enumerate(labels):
            xs = x0 - 0.4 + width * (i + 0.5)
            vals = [np.asarray(found.get((lab, mode, f), []), float) * 1e3 for f in paper.FREQUENCIES]
            mean = [v.mean() if v.size else np.nan for v in vals]
            sd = [v.std(ddof=1) if v.size > 1 else 0.0 for v in vals]
            line = ax.errorbar(xs, mean, yerr=sd, fmt="o", ms=5, capsize=3, label=lab)
            ref = [paper.lookup("table2", lab, "e_rms", f) for f in paper.FREQUENCIES]
            if any(r is not None for r in ref):
                ax.plot(xs, [np.nan if r is None else r * 1e3 for r in ref], "D", ms=7, mfc="none",
                        color=line[0].get_color(), label=f"{lab}, paper" if mode == MODES[0] else None)
        ax.set_xticks(x0, [f"{f:g} Hz" for f in paper.FREQUENCIES])
        ax.set_title(MODE_LABEL.get(mode, mode), fontsize=10)
        ax.grid(alpha=0.3, axis="y")
        ax.set_ylim(bottom=0.0)
    axes[0, 0].set_ylabel("e_rms, measured force [mN]")
    fig.suptitle(title, fontsize=10)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.04),
               ncol=min(6, 2 * len(labels)), fontsize=8, frameon=False)
    fig.text(0.01, 0.01, "mean ± sd over noise seeds 0-4; open diamonds: the paper's Table II", fontsize=7,
             color="0.35")
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    return fig


def run_compare(specs: list, out_dir: Path | None = None, gains: str = "paper", workers: int | None = None,
                flavour: str | None = "auto", echo=print, show=None, ports: dict | None = None) -> Path:
    """Compare the controllers `specs` (law names and/or FMU paths) into out_dir/compare/ (default results/compare/):
    its suite file compare.toml, the suite's results (run_suite) and compare.png. Returns the folder."""
    from usmforce.files import atomic_write_text
    from usmforce.studies.suite import run_suite
    controllers = controllers_of(specs, gains, ports)
    folder = (paths.results_dir() if out_dir is None else Path(out_dir)) / "compare"
    folder.mkdir(parents=True, exist_ok=True)
    suite_file = folder / "compare.toml"   # the suite, kept with its results (`usmforce plot --suite` reads it)
    atomic_write_text(suite_file, suite_text(controllers))
    suite_dir = run_suite(str(suite_file), folder.parent, echo=echo, workers=workers, show=show, flavour=flavour)
    summary = json.loads((suite_dir / "summary.json").read_text())
    import matplotlib.pyplot as plt
    fig = figure(cells(summary, controllers), controllers, summary[0]["suite"] if summary else "comparison")
    fig.savefig(suite_dir / "compare.png", dpi=100)
    plt.close(fig)
    echo(f"  figure {suite_dir / 'compare.png'}")
    return suite_dir
