"""The figures of a suite, one per part (a paper table, Fig. 7), drawn once when the suite's runs are done.

A part's figure is a grid laid out like its table: one row per table row (the controller, or "k_i = 3947.61" /
"k_i = 0"), one column per reference frequency (or per run, when the part has one frequency), every
panel on the same y scale, both master orders in each panel (Gauss-Seidel above Jacobi).
- tracking parts (Tables I-III): the tables' error, the measured force f - f_ref [mN], over the
  metrics window, with each order's e_rms of the drawn run in the panel;
- contact parts (Fig. 7): the true force f_true [mN] over the whole run with f_ref and the settling
  band, and below it the contact transient (the first 0.5 s after contact), so that the overshoot the
  contact table reports is inside the axes. A run whose verdict is not stable (a limit cycle) gets
  its own y scale, said in red in its panel, so that it neither hides nor squashes the others.
The suite (usmforce.studies.suite) decides what goes where; this module only draws a `Part`.
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FORMATS = ("png", "svg", "pdf")
ORDER_STYLE = {"gauss-seidel": dict(color="C0", lw=0.8, zorder=3, label="Gauss-Seidel"),
               "jacobi": dict(color="C1", lw=0.8, alpha=0.75, zorder=2, label="Jacobi")}
ORDER_SHORT = {"gauss-seidel": "GS", "jacobi": "J"}


@dataclass
class Panel:
    """One table cell: each master order's run (the first noise seed) and its metrics."""
    runs: dict                      # mode -> (result with .time and .column(name), metrics dict)


@dataclass
class Part:
    title: str
    name: str                       # the file stem: table1, table2, table3, fig7
    kind: str                       # "tracking" or "contact"
    rows: list                      # row labels, top to bottom
    cols: list                      # column labels, left to right ("" for a single column)
    panels: dict                    # (row, col) -> Panel
    note: str = ""                  # seed and flavour, for the caption
    meta: dict = field(default_factory=dict)   # window (tracking), band (contact)


def figure(part: Part):
    """The part's matplotlib Figure (the caller closes it)."""
    return _tracking(part) if part.kind == "tracking" else _contact(part)


def draw(part: Part, folder: Path, fmt: str = "png") -> Path:
    """Write the part's figure to folder/<part.name>.<fmt>."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: use one of {', '.join(FORMATS)}")
    fig = figure(part)
    path = Path(folder) / f"{part.name}.{fmt}"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _series(result, columns) -> tuple:
    return (result.time, *(result.column(c) for c in columns))


def _grid(part: Part, rows: int, cols: int, height: float):
    # tracking: one y scale for all panels; contact: set per row below (a limit cycle gets its own)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols + 1.2, height * rows + 1.3), squeeze=False,
                             sharex="col" if part.kind == "tracking" else False, sharey=part.kind == "tracking")
    return fig, axes


def _caption(fig, part: Part, what: str) -> tuple:
    """Title (wrapped), the legend of the master orders under it, the caption at the bottom; returns the
    rect (in figure fractions) that the panels may fill."""
    height = fig.get_size_inches()[1]
    lines = textwrap.wrap(part.title, 110)
    fig.suptitle("\n".join(lines), fontsize=10, y=1 - 0.08 / height, va="top")
    title_in = 0.08 + 0.2 * len(lines)
    handles = [plt.Line2D([], [], **{k: v for k, v in s.items() if k != "zorder"}) for s in ORDER_STYLE.values()]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1 - title_in / height), fontsize=8,
               ncol=2, frameon=False)
    caption = textwrap.wrap(f"{what}; {part.note}", 190)
    fig.text(0.01, 0.05 / height, "\n".join(caption), fontsize=8, color="0.35", va="bottom")
    # tight_layout keeps the panels below the suptitle itself (it adds the title's height to the rect's top): the
    # rect leaves the legend's row (0.25 in) under it, and the caption its room at the bottom
    return (0, (0.1 + 0.16 * len(caption)) / height, 1, 1 - 0.25 / height)


def _tracking(part: Part):
    transpose = part.cols == [""] and len(part.rows) > 1   # one frequency: the runs side by side
    cells = [[(r, c) for c in part.cols] for r in part.rows]
    if transpose:
        cells = [[(r, "") for r in part.rows]]
    fig, axes = _grid(part, len(cells), len(cells[0]), 2.0)
    w0, w1 = part.meta["window"]
    for i, line in enumerate(cells):
        for j, key in enumerate(line):
            ax = axes[i, j]
            panel = part.panels.get(key)
            ax.set_title(", ".join(x for x in (key[0], key[1]) if x), fontsize=9)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if panel is None:
                ax.text(0.5, 0.5, "not run (or failed)", transform=ax.transAxes, ha="center", fontsize=8)
                continue
            text = []
            for mode in sorted(panel.runs, key=list(ORDER_STYLE).index):
                folder, metrics = panel.runs[mode]
                t, f, f_ref = _series(folder, ("plant.f", "reference.f_ref"))
                w = (t >= w0 - 1e-12) & (t <= w1 + 1e-12)
                ax.plot(t[w], (f[w] - f_ref[w]) * 1e3, **{k: v for k, v in ORDER_STYLE[mode].items() if k != "label"})
                text.append(f"{ORDER_SHORT[mode]} {metrics['measured']['e_rms'] * 1e3:.2f}")
            ax.text(0.02, 0.96, "e_rms " + " / ".join(text) + " mN", transform=ax.transAxes, fontsize=7, va="top",
                    bbox=dict(facecolor="white", alpha=0.8, lw=0, pad=1))
            ax.set_xlim(w0, w1)
        axes[i, 0].set_ylabel("f - f_ref [mN]", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    rect = _caption(fig, part, f"the tables' error: measured force f - f_ref over the metrics window {w0:g}-{w1:g} s, "
                               "one y scale for every panel")
    fig.tight_layout(rect=rect)
    return fig


CONTACT_PER_LINE = 5   # contact panels side by side; more wrap into further lines (each a full and a zoomed row)


def _contact(part: Part):
    keys = [(r, c) for r in part.rows for c in part.cols]
    lines = -(-len(keys) // CONTACT_PER_LINE)
    cols = min(len(keys), CONTACT_PER_LINE)
    fig, grid = _grid(part, 2 * lines, cols, 2.3)
    # axes[0][j], axes[1][j]: the full and the zoomed panel of run j
    axes = [[grid[2 * (j // cols), j % cols] for j in range(len(keys))],
            [grid[2 * (j // cols) + 1, j % cols] for j in range(len(keys))]]
    for j in range(len(keys), lines * cols):
        grid[2 * (j // cols), j % cols].set_visible(False)
        grid[2 * (j // cols) + 1, j % cols].set_visible(False)
    band = part.meta["band"] * 1e3
    shared = [], []                 # the stable runs' full and zoomed y ranges
    own = []
    for j, key in enumerate(keys):
        full, zoom = axes[0][j], axes[1][j]
        full.set_title(", ".join(x for x in key if x), fontsize=9)
        panel = part.panels.get(key)
        for ax in (full, zoom):
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        if panel is None:
            full.text(0.5, 0.5, "not run (or failed)", transform=full.transAxes, ha="center", fontsize=8)
            continue
        contact = [m.get("contact", {}).get("contact_time") for _, m in panel.runs.values()]
        t_c = min((c for c in contact if c is not None), default=0.0)
        z0, z1 = max(0.0, t_c - 0.05), t_c + 0.5
        stable = all(m.get("verdict", "stable") == "stable" for _, m in panel.runs.values())
        lo = hi = zlo = zhi = 0.0
        for mode in sorted(panel.runs, key=list(ORDER_STYLE).index):
            folder, metrics = panel.runs[mode]
            t, f_true, f_ref = _series(folder, ("plant.f_true", "reference.f_ref"))
            style = {k: v for k, v in ORDER_STYLE[mode].items() if k != "label"}
            full.plot(t, f_true * 1e3, **style)
            w = (t >= z0) & (t <= z1)
            zoom.plot(t[w], f_true[w] * 1e3, **style)
            lo, hi = min(lo, float(np.min(f_true)) * 1e3), max(hi, float(np.max(f_true)) * 1e3)
            zlo, zhi = min(zlo, float(np.min(f_true[w])) * 1e3), max(zhi, float(np.max(f_true[w])) * 1e3)
        target = float(f_ref[-1]) * 1e3
        for ax in (full, zoom):
            ax.axhline(target, color="k", ls="--", lw=0.8)
            ax.axhspan(target - band, target + band, color="C2", alpha=0.15, lw=0)
        full.set_xlim(0.0, float(t[-1]))
        zoom.set_xlim(z0, z1)
        full.axvspan(z0, z1, color="0.5", alpha=0.12, lw=0)
        if stable:
            shared[0].append((lo, hi))
            shared[1].append((zlo, zhi))
        else:
            verdicts = sorted({m.get("verdict") for _, m in panel.runs.values()} - {"stable"})
            for ax, (a, b) in ((full, (lo, hi)), (zoom, (zlo, zhi))):
                own.append((ax, a, b))
            full.text(0.02, 0.96, f"own y scale: {', '.join(verdicts)}", transform=full.transAxes, fontsize=7,
                      va="top", color="C3", bbox=dict(facecolor="white", alpha=0.8, lw=0, pad=1))
    for row, ranges in enumerate(shared):
        if ranges:
            a, b = min(r[0] for r in ranges), max(r[1] for r in ranges)
            for ax in axes[row]:
                if not any(ax is o for o, _, _ in own):
                    ax.set_ylim(*_padded(a, b))
    for ax, a, b in own:
        ax.set_ylim(*_padded(a, b))
    for line in range(lines):
        grid[2 * line, 0].set_ylabel("f_true [mN]", fontsize=8)
        grid[2 * line + 1, 0].set_ylabel("f_true, contact [mN]", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time [s]", fontsize=8)
    rect = _caption(fig, part, f"true contact force f_true, dashed: f_ref, green: the settling band +/-{band:g} mN; "
                               "bottom: the first 0.5 s after contact (grey above); one y scale per row for the stable runs")
    fig.tight_layout(rect=rect)
    return fig


def _padded(lo: float, hi: float) -> tuple:
    pad = 0.05 * (hi - lo) if hi > lo else 1.0
    return lo - pad, hi + pad
