"""Plots like the paper's figures: a run's force vs reference, tracking error and command (Figs. 5-7), and
the README's Table II picture. A suite's per-part figures: usmforce.reports.suite_figures."""
from __future__ import annotations

import json

from pathlib import Path

import matplotlib

from usmforce.errors import MissingDataError

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def force_plot(result, path: Path, title: str = "", window=None, zoom=None) -> None:
    """The per-run figure (force_figure) written to `path`."""
    fig = force_figure(result, title, window, zoom)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def force_figure(result, title: str = "", window=None, zoom=None):
    """Force vs reference, tracking error and command of a run (anything with .time and .column()).
    zoom = (t0, t1): a fourth panel with the forces over that interval (the contact transient)."""
    t = result.time
    f_ref, f, f_true = (result.column(c) for c in ("reference.f_ref", "plant.f", "plant.f_true"))
    if zoom is not None:
        fig = plt.figure(figsize=(8, 9.5))
        grid = fig.add_gridspec(4, 1, height_ratios=[2, 1.2, 1, 2.2], hspace=0.5, top=0.95, bottom=0.06)
        a1 = fig.add_subplot(grid[0])
        a2 = fig.add_subplot(grid[1], sharex=a1)
        a3 = fig.add_subplot(grid[2], sharex=a1)
        az = fig.add_subplot(grid[3])
        w = (t >= zoom[0]) & (t <= zoom[1])
        az.plot(t[w], f[w] * 1e3, lw=0.6, color="0.6", label="f measured")
        az.plot(t[w], f_true[w] * 1e3, lw=1.2, label="f true")
        az.plot(t[w], f_ref[w] * 1e3, "--", lw=1.0, color="k", label="f_ref")
        az.set_xlim(*zoom)
        az.set_ylabel("force [mN]")
        az.set_xlabel("time [s]")
        az.set_title(f"zoom: contact transient, {zoom[0]:.3g} .. {zoom[1]:.3g} s (orange band above)", fontsize=9)
        az.legend(loc="lower right", fontsize=8)
        az.grid(alpha=0.3)
    else:
        fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 7), sharex=True,
                                         gridspec_kw={"height_ratios": [2, 1.2, 1]})
    a1.plot(t, f, lw=0.6, color="0.6", label="f measured")
    a1.plot(t, f_true, lw=1.0, label="f true")
    a1.plot(t, f_ref, "--", lw=1.0, color="k", label="f_ref")
    a1.set_ylabel("force [N]")
    a1.legend(loc="upper right", fontsize=8)
    a1.set_title(title)
    a2.plot(t, (f - f_ref) * 1e3, lw=0.5, color="0.6", label="measured")
    a2.plot(t, (f_true - f_ref) * 1e3, lw=0.9, label="true")
    a2.set_ylabel("error [mN]")
    a2.legend(loc="upper right", fontsize=8)
    a3.plot(t, result.column("controller.u"), lw=0.8, color="C3")
    a3.set_ylabel("u [V]")
    a3.set_xlabel("time [s]")
    if window is not None:
        for a in (a1, a2, a3):
            a.axvspan(window[0], window[1], color="C2", alpha=0.06, lw=0)
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
    if zoom is not None:
        for a in (a1, a2):
            a.tick_params(labelbottom=False)
            a.axvspan(zoom[0], zoom[1], color="C1", alpha=0.12, lw=0)
    else:
        fig.tight_layout()
    return fig


def contact_zoom(metrics: dict, stop: float):
    """The zoom interval of a contact run: from shortly before the first contact to its settling
    (at least 0.2 s after contact), or None without contact."""
    c = metrics.get("contact") or {}
    t_c = c.get("contact_time")
    if t_c is None:
        return None
    settled = c.get("settling_time")
    end = t_c + 0.3 if settled is None or settled > t_c + 0.5 else max(t_c + 0.2, settled + 0.1)
    return (max(0.0, t_c - 0.05), min(stop, end))


def table2_figure(suite_dir: Path, path: Path, frequency: str = "0.5Hz", t0: float = 6.0, t1: float = 10.0) -> Path:
    """The README's picture: every controller's Table II run (Gauss-Seidel) at one frequency: the
    true forces beside the reference (legend outside the data), then one error panel per controller."""
    from usmforce.controllers import LAWS
    from usmforce.files import read_csv
    suite_dir = Path(suite_dir)
    if not suite_dir.is_dir():
        raise MissingDataError(f"{suite_dir}: no such results folder (run `usmforce suite table2` or "
                                f"`usmforce suite paper` first)")
    # a suite with seeds names its runs ..._seed<n>: the figure draws the first seed
    found = [(i, name, next((c for c in (suite_dir / f"table2_{name}_{frequency}" / "timeseries.csv",
                                          suite_dir / f"table2_{name}_{frequency}_seed0" / "timeseries.csv")
                             if c.is_file()), None)) for i, name in enumerate(LAWS)]
    found = [x for x in found if x[2] is not None]
    if not found:
        raise MissingDataError(f"{suite_dir}: no Table II run at {frequency} (table2_<controller>_{frequency}/"
                                "timeseries.csv); run `usmforce suite table2` into this folder first")
    n = len(found)
    fig = plt.figure(figsize=(10, 3.2 + 1.25 * n))
    grid = fig.add_gridspec(1 + n, 1, height_ratios=[2.6] + [1] * n, hspace=0.15)
    a1 = fig.add_subplot(grid[0])
    styles = ["-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1))]
    ref_done, err_axes, lim = False, [], 0.0
    series = []
    for k, (i, name, csv) in enumerate(found):
        names, data = read_csv(csv)
        t = data[:, 0]
        w = (t >= t0) & (t <= t1)
        f_ref, f_true, f_meas = (data[w, names.index(c)] for c in ("reference.f_ref", "plant.f_true", "plant.f"))
        if not ref_done:
            a1.plot(t[w], f_ref * 1e3, color="k", lw=2.2, alpha=0.35, label="f_ref")
            ref_done = True
        a1.plot(t[w], f_true * 1e3, lw=1.0, color=f"C{i}", ls=styles[k % len(styles)], label=name)
        e = (f_meas - f_ref) * 1e3     # the tables' error: measured force
        metrics = json.loads((csv.parent / "metrics.json").read_text())
        series.append((i, name, t[w], e, metrics["measured"]["e_rms"] * 1e3, metrics["window"]))
        lim = max(lim, float(np.max(np.abs(e))))
    a1.set_ylabel("true contact force [mN]")
    a1.set_title(f"Table II scenario, {frequency} S-curve, one membrane layer, Gauss-Seidel "
                 "(usmforce suite table2)", fontsize=10)
    a1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    a1.tick_params(labelbottom=False)
    a1.grid(alpha=0.3)
    for k, (i, name, t, e, e_rms, window) in enumerate(series):
        ax = fig.add_subplot(grid[1 + k], sharex=a1)
        ax.plot(t, e, lw=0.8, color=f"C{i}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylim(-lim * 1.1, lim * 1.1)
        ax.text(1.01, 0.5, f"{name}\ne_rms {e_rms:.2f} mN\n({window[0]:g}-{window[1]:g} s)", transform=ax.transAxes,
                fontsize=8, va="center")
        ax.set_ylabel("error\n[mN]", fontsize=8)
        ax.grid(alpha=0.3)
        if k < n - 1:
            ax.tick_params(labelbottom=False)
        err_axes.append(ax)
    err_axes[-1].set_xlabel("time [s]")
    fig.text(0.01, 0.02, "top: true contact force; panels: the tables' error, measured force f - f_ref (noise seed 0), "
             "and its e_rms over the metrics window", fontsize=7, color="0.4")
    fig.subplots_adjust(left=0.09, right=0.84, top=0.95, bottom=0.07)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
