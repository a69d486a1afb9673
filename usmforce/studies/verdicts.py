"""The verdict of one run of the robustness suite (docs/robustness.md), and its thresholds."""
from __future__ import annotations

VERDICTS = ("stable", "degraded", "limit cycle", "diverged", "FMU error")
DEGRADED = 3.0      # x the controller's nominal true-force e_rms
SAT_TAIL = 0.05     # fraction of the last 2 s at the actuator limit that marks a limit cycle
F_RUNAWAY = 1.0     # N, ten times the S-curve peak: a bounded force beyond it is a runaway


def verdict(metrics: dict | None, error: str | None, nominal_true: float | None) -> str:
    if metrics is None:
        text = error or ""
        return "diverged" if ("diverged" in text or "non-finite" in text) else "FMU error"
    lim = metrics["limits"]
    if lim["f_true_peak"] > F_RUNAWAY:
        return "diverged"
    if lim["sat_fraction_tail"] > SAT_TAIL:
        return "limit cycle"
    if nominal_true is not None and metrics["true"]["e_rms"] > DEGRADED * nominal_true:
        return "degraded"
    if metrics.get("contact") and metrics["contact"].get("settling_time") is None:
        return "degraded"
    return "stable"
