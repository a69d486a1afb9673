"""Plots of a sweep: tracking error vs each swept axis, one line per controller.

Grouping ("per controller"): by the `variant` axis if the sweep has one, else by its first
overlay axis (e.g. tuned/hand-tuned set-ups), else one group (the base scenario's variant).
For each other axis with two or more values, `sweep_<axis>.png` shows measured e_rms (top) and
e_max (bottom) against the axis value: the line is the mean over the remaining axes (e.g. noise
seeds), the band their min..max. Numeric axes are plotted on their values (log scale when they
span more than a decade) with their unit, others (layer parameter sets, ids, seeds) as categories
in sweep order.
Failed runs are left out (they are in the table).
"""
from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _key(v):
    return "+".join(map(str, v)) if isinstance(v, list) else v


def axis_unit(key: str) -> str:
    """The unit of a swept scenario key ("" for a label or a dimensionless value), from the
    variable tables of the FMUs."""
    if key in ("stop_time", "step_size"):
        return "s"
    comp, _, name = key.partition(".")
    if comp == "plant":
        from usmforce.plant.stage import VARIABLES
    elif comp == "reference":
        from usmforce.plant.reference import VARIABLES
    elif comp == "controller":
        from usmforce.controllers import LAWS
        import importlib
        VARIABLES = [v for law in LAWS.values() for v in importlib.import_module(law.__module__).VARIABLES]
    else:
        return ""
    unit = next((v.unit for v in VARIABLES if v.name == name), "")
    return "" if unit in (None, "1") else unit


def sweep_plots(sweep, rows, out: Path) -> list:
    done = [r for r in rows if r["status"] == "done"]
    if not done:
        return []
    group_axis = next((a for a in sweep.axes if a.key == "variant"), None) or \
        next((a for a in sweep.axes if a.overlay), None)
    gkey = group_axis.key if group_axis else "variant"
    groups = list(dict.fromkeys(_key(r[gkey]) for r in done))
    paths = []
    for axis in sweep.axes:
        if axis is group_axis or len(axis.labels) < 2:
            continue
        numeric = (all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in axis.labels)
                   and not axis.key.endswith("seed"))   # a seed is a name, not a quantity
        xs = [_key(v) for v in axis.labels]
        pos = {x: (float(x) if numeric else i) for i, x in enumerate(xs)}
        fig, axes = plt.subplots(2, 1, figsize=(8.5, 6), sharex=True)
        for g in groups:
            for ax, metric in zip(axes, ("e_rms", "e_max")):
                px, mean, lo, hi = [], [], [], []
                for x in xs:
                    vals = [r[metric] for r in done if _key(r[gkey]) == g and _key(r[axis.key]) == x
                            and r.get(metric) is not None]
                    if vals:
                        px.append(pos[x])
                        mean.append(np.mean(vals))
                        lo.append(min(vals))
                        hi.append(max(vals))
                if not px:
                    continue
                line, = ax.plot(px, np.array(mean) * 1e3, "o-", ms=4, label=str(g))
                if any(h > l for l, h in zip(lo, hi)):
                    ax.fill_between(px, np.array(lo) * 1e3, np.array(hi) * 1e3, color=line.get_color(), alpha=0.15)
        for ax, metric in zip(axes, ("e_rms", "e_max")):
            ax.set_ylabel(f"{metric} (measured) [mN]")
            ax.grid(alpha=0.3)
        if numeric and min(pos.values()) > 0 and max(pos.values()) / min(pos.values()) > 10:
            axes[1].set_xscale("log")
        if not numeric:
            axes[1].set_xticks(list(pos.values()), [str(x) for x in xs], rotation=20, fontsize=8)
        unit = axis_unit(axis.key)
        axes[1].set_xlabel(axis.key + (f" [{unit}]" if unit else ""))
        axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        others = [a.key for a in sweep.axes if a is not group_axis and a is not axis and len(a.labels) > 1]
        axes[0].set_title(f"{sweep.name}: error vs {axis.key}" + (f" (mean, band: min..max over {', '.join(others)})"
                                                                  if others else ""), fontsize=9)
        fig.tight_layout()
        path = Path(out) / f"sweep_{re.sub(r'[^A-Za-z0-9_.-]+', '_', axis.key)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
