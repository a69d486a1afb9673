"""Plots like the paper's figures: force vs reference and the tracking error (Figs. 5-7)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def force_plot(result, path: Path, title: str = "", window=None) -> None:
    """The per-run figure (force_figure) written to `path`."""
    fig = force_figure(result, title, window)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def force_figure(result, title: str = "", window=None):
    """Force vs reference, tracking error and command of a run (anything with .time and .column())."""
    t = result.time
    f_ref, f, f_true = (result.column(c) for c in ("reference.f_ref", "plant.f", "plant.f_true"))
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
    fig.tight_layout()
    return fig


def suite_overview(suite_dir: Path, runs, path: Path) -> None:
    """One row per run: tracking error over time (from each run's CSV)."""
    from .run import read_csv
    if not runs:
        return
    n = len(runs)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.3 * n + 0.8), sharex=True, squeeze=False)
    for ax, (run_id, sc) in zip(axes[:, 0], runs):
        names, data = read_csv(Path(suite_dir) / run_id / "timeseries.csv")
        t = data[:, 0]
        e = data[:, names.index("plant.f")] - data[:, names.index("reference.f_ref")]
        et = data[:, names.index("plant.f_true")] - data[:, names.index("reference.f_ref")]
        ax.plot(t, e * 1e3, lw=0.4, color="0.65")
        ax.plot(t, et * 1e3, lw=0.8)
        ax.set_ylabel("mN", fontsize=8)
        ax.text(0.01, 0.8, run_id, transform=ax.transAxes, fontsize=8)
        lim = max(1.0, float(np.percentile(np.abs(e), 99.5)) * 1e3 * 1.3)
        ax.set_ylim(-lim, lim)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("force tracking error f - f_ref (grey: measured, blue: true)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def table2_figure(suite_dir: Path, path: Path, frequency: str = "0.5Hz", t0: float = 6.0, t1: float = 10.0) -> None:
    """The README's picture: every controller's Table II run at one frequency, force and error."""
    from controller_fmu import LAWS
    from .run import read_csv
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, gridspec_kw={"height_ratios": [1.3, 1]})
    ref_done = False
    for i, name in enumerate(LAWS):
        csv = Path(suite_dir) / f"table2_{name}_{frequency}" / "timeseries.csv"
        if not csv.is_file():
            continue
        names, data = read_csv(csv)
        t = data[:, 0]
        w = (t >= t0) & (t <= t1)
        f_ref, f, f_true = (data[w, names.index(c)] for c in ("reference.f_ref", "plant.f", "plant.f_true"))
        if not ref_done:
            a1.plot(t[w], f_ref, "k--", lw=1.2, label="f_ref")
            ref_done = True
        a1.plot(t[w], f_true, lw=0.9, color=f"C{i}", label=name)
        a2.plot(t[w], (f_true - f_ref) * 1e3, lw=0.8, color=f"C{i}", label=name)
    a1.set_ylabel("true contact force [N]")
    a1.set_title(f"Table II scenario, {frequency} S-curve, one membrane layer (usmforce suite table2)")
    a1.legend(loc="upper right", fontsize=8, ncol=3)
    a2.set_ylabel("f_true - f_ref [mN]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":  # python -m usmforce.plots RESULTS_SUITE_DIR OUT.png
    import sys
    table2_figure(Path(sys.argv[1]), Path(sys.argv[2]))
