"""Suite tables (mN, 3 significant figures, controllers x frequencies, GS and Jacobi side by side,
the paper beside, contact in its own table) and `suite --workers 2` equal to a suite on one worker."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from usmforce.cli import main
from usmforce.files import read_csv
from usmforce.studies.suite import run_suite
from conftest import ROOT

# the paper's Table II values in mN (Liang et al., IROS 2020; docs/paper-results.md)
PAPER_RMS = {"BCITSMC": ("1.6", "1.7"), "PIDC": ("7.1", "10.8")}    # 0.5 / 1 Hz
PAPER_MAX = {"BCITSMC": ("4.5", "5.7"), "PIDC": ("14.1", "25.7")}


def _suite(tmp: Path) -> Path:
    (tmp / "contact.toml").write_text(
        f'title = "mini contact"\nbase = "{ROOT}/scenarios/paper/fig7_contact.toml"\n'
        'modes = ["gauss-seidel", "jacobi"]\n'
        '[[runs]]\nid = "c_BCITSMC"\nvariant = "BCITSMC"\nstop_time = 0.6\nmetrics_window = [0.3, 0.6]\n'
        '[[runs]]\nid = "c_PIDC"\nvariant = "PIDC"\nstop_time = 0.6\nmetrics_window = [0.3, 0.6]\n')
    runs = "".join(f'[[runs]]\nid = "t_{v}_{f}Hz"\nrow = "{v}"\nvariant = "{v}"\nreference = {{ frequency = {f} }}\n'
                   for v in ("BCITSMC", "PIDC") for f in (0.5, 1.0))
    path = tmp / "mini.toml"
    path.write_text(f'title = "mini Table II"\nbase = "{tmp}/short.toml"\nincludes = ["contact"]\n'
                    'modes = ["gauss-seidel", "jacobi"]\npaper_table = "table2"\n' + runs)
    (tmp / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = 0.6\n'
                                    'metrics_window = [0.3, 0.6]\n')
    return path


def mn(v):  # written out again here, independent of usmforce.run._mn
    x = v * 1000.0
    if abs(x) >= 100:
        return str(int(round(x)))
    s = f"{x:.{2 - int(np.floor(np.log10(abs(x))))}f}" if x != 0 else "0.00"
    return s


@pytest.fixture(scope="module")
def sequential(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("suite")
    suite = _suite(tmp)
    lines = []
    run_suite(str(suite), tmp / "seq", echo=lines.append, workers=1)
    return tmp, suite, tmp / "seq" / "mini", lines


def _metrics(d: Path, rid: str) -> dict:
    m = json.loads((d / rid / "metrics.json").read_text())
    # the metrics are what the time series say (computed here from the CSV)
    names, data = read_csv(d / rid / "timeseries.csv")
    t = data[:, 0]
    w = (t >= m["window"][0] - 1e-12) & (t <= m["window"][1] + 1e-12)
    e = data[w, names.index("plant.f")] - data[w, names.index("reference.f_ref")]
    assert m["measured"]["e_rms"] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert m["measured"]["e_max"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
    return m


def test_tracking_table_layout_and_values(sequential):
    _, _, d, _ = sequential
    md = (d / "table.md").read_text()
    lines = md.splitlines()
    i = lines.index("### mini Table II")
    head = lines[i + 2]
    assert head == ("| controller | e_rms GS 0.5 / 1 Hz [mN] | e_rms Jacobi 0.5 / 1 Hz [mN] | paper | "
                    "e_max GS 0.5 / 1 Hz [mN] | e_max Jacobi 0.5 / 1 Hz [mN] | paper |")
    assert lines[i + 3] == "|---|---|---|---|---|---|---|"
    for k, v in enumerate(("PIDC", "BCITSMC")):     # the paper's row order
        cells = [c.strip() for c in lines[i + 4 + k].strip("|").split("|")]
        want = [v]
        for metric, paper in (("e_rms", PAPER_RMS), ("e_max", PAPER_MAX)):
            for suffix in ("", "_jacobi"):
                want.append(" / ".join(mn(_metrics(d, f"t_{v}_{f}Hz{suffix}")["measured"][metric])
                                       for f in (0.5, 1.0)))
            want.append(" / ".join(paper[v]))
        assert cells == want
    # Gauss-Seidel and Jacobi really are different runs
    a = _metrics(d, "t_BCITSMC_0.5Hz")["measured"]["e_rms"]
    assert a != _metrics(d, "t_BCITSMC_0.5Hz_jacobi")["measured"]["e_rms"]


def test_contact_metrics_have_their_own_table(sequential):
    _, _, d, _ = sequential
    lines = (d / "table.md").read_text().splitlines()
    i = lines.index("### mini contact")
    assert lines[i + 2] == ("| controller | overshoot GS [mN] | overshoot Jacobi [mN] | settling time GS [s] "
                            "(band +/-5.00 mN) | settling time Jacobi [s] (band +/-5.00 mN) |")
    for k, v in enumerate(("BCITSMC", "PIDC")):
        cells = [c.strip() for c in lines[i + 4 + k].strip("|").split("|")]
        want = [v]
        cs = [json.loads((d / f"c_{v}{s}" / "metrics.json").read_text())["contact"] for s in ("", "_jacobi")]
        want += [mn(c["overshoot"]) for c in cs]
        want += ["not settled" if c["settling_time"] is None else f"{c['settling_time']:.3f}" for c in cs]
        assert cells == want
    assert "contact:" not in "\n".join(lines) and "never" not in "\n".join(lines)   # no fake rows any more


def test_progress_lines_in_mN(sequential):
    _, _, d, lines = sequential
    m = _metrics(d, "t_PIDC_1.0Hz")["measured"]
    line = next(x for x in lines if " t_PIDC_1.0Hz " in x)
    assert f"e_rms {mn(m['e_rms'])} mN  e_max {mn(m['e_max'])} mN" in line
    assert line.startswith("[") and "/12]" in line


def test_suite_workers_give_the_sequential_results_and_print_table_md(sequential, tmp_path, capsys):
    tmp, suite, seq, _ = sequential
    assert main(["suite", str(suite), "--out", str(tmp_path), "--workers", "2", "--flavour", "python"]) == 0
    out, err = capsys.readouterr()
    par = tmp_path / "mini"
    md = (par / "table.md").read_text()
    assert out == md + "\n"                              # stdout: exactly the table.md text
    assert md == (seq / "table.md").read_text()          # same numbers as one at a time
    assert "\r" not in err and sum(" mN  e_max " in x for x in err.splitlines()) == 12   # a line per run, stderr
    ids = sorted(p.name for p in seq.iterdir() if p.is_dir())
    assert ids == sorted(p.name for p in par.iterdir() if p.is_dir()) and len(ids) == 12
    for rid in ids:
        assert (par / rid / "timeseries.csv").read_bytes() == (seq / rid / "timeseries.csv").read_bytes(), rid
        a, b = (json.loads((x / rid / "metrics.json").read_text()) for x in (seq, par))
        for k in ("wall_time_s", "real_time_factor"):
            a.pop(k), b.pop(k)
        assert a == b, rid
        assert (par / rid / "provenance.json").is_file() and (par / rid / "columns.json").is_file()


def _parts(d: Path, suite: Path) -> dict:
    from usmforce.studies.suite import figure_parts, load_suite
    rows = [(title, table, rid, row, sc, json.loads((d / rid / "metrics.json").read_text()), None)
            for title, table, runs in load_suite(str(suite)) for rid, row, sc in runs]
    return {p.name: p for p in figure_parts(d, rows)}


def test_suite_figures_are_laid_out_as_the_tables_on_shared_scales(sequential):
    """One figure per part, written by the suite: the tracking grid has the table's rows (the paper's row
    order) and frequency columns, one y scale for every panel that holds every drawn error, both orders in
    each panel, x over the metrics window; the contact figure has the whole run and the contact
    transient, with each run's overshoot inside the axes (the earlier overview clipped it away)."""
    from usmforce.reports.suite_figures import figure
    _, suite, d, lines = sequential
    assert (d / "table2.png").stat().st_size > 20_000 and (d / "c.png").stat().st_size > 20_000
    assert any(line.endswith("table2.png") for line in lines)
    parts = _parts(d, suite)
    fig = figure(parts["table2"])
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in axes] == ["PIDC, 0.5 Hz", "PIDC, 1 Hz", "BCITSMC, 0.5 Hz", "BCITSMC, 1 Hz"]
    assert len({ax.get_ylim() for ax in axes}) == 1
    lo, hi = axes[0].get_ylim()
    for ax in axes:
        assert len(ax.lines) == 2 and ax.get_xlim() == (0.3, 0.6)
        for line in ax.lines:
            y = line.get_ydata()
            assert lo <= y.min() and y.max() <= hi
    # the panel's error is the measured-force error of that run, in mN, over the window
    names, data = read_csv(d / "t_BCITSMC_1.0Hz" / "timeseries.csv")
    w = (data[:, 0] >= 0.3 - 1e-12) & (data[:, 0] <= 0.6 + 1e-12)
    e = (data[w, names.index("plant.f")] - data[w, names.index("reference.f_ref")]) * 1e3
    np.testing.assert_array_equal(axes[3].lines[0].get_ydata(), e)
    contact = figure(parts["c"])
    top = [ax for ax in contact.axes if ax.get_title()]
    assert [ax.get_title() for ax in top] == ["BCITSMC", "PIDC"]
    for ax, v in zip(top, ("BCITSMC", "PIDC")):
        peak = max(json.loads((d / f"c_{v}{s}" / "metrics.json").read_text())["limits"]["f_true_peak"]
                   for s in ("", "_jacobi")) * 1e3
        assert ax.get_ylim()[1] > peak and ax.get_xlim() == (0.0, 0.6)


def test_plot_draws_a_suites_figures_again_as_svg_and_a_runs_figure(sequential, tmp_path, capsys):
    _, suite, d, _ = sequential
    assert main(["plot", str(d), "--format", "svg", "--suite", str(suite)]) == 0
    out = capsys.readouterr().out
    for name in ("table2", "c"):
        assert f"wrote {d / name}.svg" in out and (d / f"{name}.svg").read_bytes().lstrip().startswith(b"<?xml")
    assert not (d / "t_PIDC_0.5Hz" / "force.png").exists()       # a suite draws no per-run figure
    assert main(["plot", str(d / "t_PIDC_0.5Hz")]) == 0
    assert (d / "t_PIDC_0.5Hz" / "force.png").stat().st_size > 10_000
    assert main(["plot", str(tmp_path)]) == 2
    assert "neither a run folder (timeseries.csv) nor a suite's results folder" in capsys.readouterr().err


def test_a_runs_flavour_comes_from_its_fmus_and_names_it_in_titles(tmp_path):
    """metrics.json's flavour is read from the FMUs that ran (their generationTool), also for a run whose
    system is a copy elsewhere (a worker's bundle); the per-run figure's title names it with the controller and
    the order (before, the title was the scenario's name alone)."""
    import shutil
    from usmforce.api import simulate
    from usmforce.experiments.run import run_title
    copy = tmp_path / "elsewhere"
    shutil.copytree(ROOT / "ssp" / "native", copy)
    for system, want in ((str(ROOT / "ssp"), "python"), (str(copy), "native")):
        r = simulate("paper/base", changes={"system": system, "variant": "PIDC", "mode": "jacobi"}, stop_time=0.02)
        assert r.metrics["flavour"] == want
        assert run_title(r.metrics) == f"base: PIDC, jacobi, {want} FMUs"


def test_seeds_give_one_run_per_seed_and_cells_with_mean_and_spread(tmp_path):
    """`seeds`: every run once per noise seed (the plant's seed set, ids suffixed), one table cell per
    (row, order, frequency) holding the mean and the sample standard deviation over the seeds, computed
    here again from each run's metrics.json."""
    (tmp_path / "short.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = 0.6\n'
                                         'metrics_window = [0.3, 0.6]\nflavour = "native"\n')
    (tmp_path / "seeds.toml").write_text(
        f'title = "seeds"\nbase = "{tmp_path}/short.toml"\nseeds = [0, 1, 2]\npaper_table = "table2"\n'
        '[[runs]]\nid = "t_{variant}"\nrow = "{variant}"\nvariant = "*"\n')
    lines = []
    out = run_suite(str(tmp_path / "seeds.toml"), tmp_path / "out", echo=lines.append)
    summary = json.loads((out / "summary.json").read_text())
    from usmforce.controllers import LAWS
    assert sorted(r["id"] for r in summary) == sorted(f"t_{v}_seed{n}" for v in LAWS for n in (0, 1, 2))
    rows = {line.split("|")[1].strip(): line for line in (out / "table.md").read_text().splitlines()
            if line.startswith("| ") and line.split("|")[1].strip() in LAWS}
    assert set(rows) == set(LAWS)
    for law in LAWS:
        vals = [json.loads((out / f"t_{law}_seed{n}" / "metrics.json").read_text())["measured"]["e_rms"]
                for n in (0, 1, 2)]
        assert len(set(vals)) == 3, "the seeds must change the noise"
        cell = rows[law].split("|")[2].strip()
        mean, sd = (float(x) for x in cell.split("±"))
        dec = len(cell.split("±")[0].split(".")[1])
        assert mean == pytest.approx(np.mean(vals) * 1e3, abs=0.51 * 10 ** -dec)
        assert sd == pytest.approx(np.std(vals, ddof=1) * 1e3, abs=0.51 * 10 ** -dec)


def test_seeds_key_is_checked(tmp_path):
    (tmp_path / "bad.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nseeds = [0, 0.5]\n'
                                       '[[runs]]\nid = "a"\n')
    from usmforce.studies.suite import load_suite
    from usmforce.experiments.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="'seeds': a list of distinct non-negative integers"):
        load_suite(str(tmp_path / "bad.toml"))


def test_a_contact_figure_wraps_its_runs_into_lines_of_five():
    """Ten contact runs (Fig. 7: five laws x two gain sets) in two lines of five, each line a row of whole runs
    and a row of contact transients, not one strip of ten panels; the unused places of a short last line are
    hidden."""
    from usmforce.reports.suite_figures import CONTACT_PER_LINE, Part, figure
    for n, lines in ((7, 2), (10, 2), (3, 1)):
        part = Part("t", "c", "contact", [f"run{i}" for i in range(n)], [""], {}, meta={"band": 0.005})
        fig = figure(part)
        titled = [ax for ax in fig.axes if ax.get_title()]
        assert [ax.get_title() for ax in titled] == [f"run{i}" for i in range(n)]
        visible = [ax for ax in fig.axes if ax.get_visible()]
        assert len(visible) == 2 * n
        cols = min(n, CONTACT_PER_LINE)
        x = sorted({round(ax.get_position().x0, 3) for ax in visible})
        y = sorted({round(ax.get_position().y0, 3) for ax in visible})
        assert len(x) == cols and len(y) == 2 * lines
        # the runs of one line share a top, the next line's lie below it
        tops = [round(ax.get_position().y0, 3) for ax in titled]
        assert tops[:cols] == [tops[0]] * cols and all(t < tops[0] for t in tops[cols:])
        plt.close(fig)
