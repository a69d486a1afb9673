"""Metrics of a run: the paper's force-tracking errors, control effort, contact transition.

Tracking (paper section V): e = f - f_ref over the metrics window [t0, t1] (after the start
transient), e_rms = sqrt(mean(e^2)) and e_max = max |e|, on the measured force f (as the
experiment does) and on the true contact force f_true. Control effort: rms and max |u| and the
mean absolute rate |du/dt| over the window. Contact (when a settle band is given): first contact
time (f_true > 0), overshoot of f_true above the final reference value, and settling time: the
first time after which |f_true - f_ref| stays within the band, if it stays there for at least
SETTLE_HOLD = 0.5 s before the run ends (else "not settled"). Limits: the fraction of samples
at the actuator limit (|u| >= u_limit, the controller's u_max; 10 V unless the run says) over
the window and over the last TAIL seconds of the run (a limit cycle keeps it high there), and
the peak true force of the whole run.
"""
from __future__ import annotations

import math

import numpy as np

from usmforce.errors import SettingError

#: the columns the metrics need: always recorded, whatever a scenario's `record` lists
METRIC_COLUMNS = ("reference.f_ref", "controller.u", "plant.f", "plant.f_true")


def window_mask(t: np.ndarray, window) -> np.ndarray:
    """The samples of the metrics window [t0, t1], ends included (to 1e-12 s: times come from k h)."""
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


def tracking(t: np.ndarray, f: np.ndarray, f_ref: np.ndarray, window) -> dict:
    mask = window_mask(t, window)
    e = f[mask] - f_ref[mask]
    if e.size == 0:
        raise SettingError(f"metrics window {window} contains no samples")
    return {"e_rms": float(np.sqrt(np.mean(e * e))), "e_max": float(np.max(np.abs(e)))}


def effort(t: np.ndarray, u: np.ndarray, window) -> dict:
    mask = window_mask(t, window)
    uw, tw = u[mask], t[mask]
    rate = np.abs(np.diff(uw)) / np.diff(tw) if uw.size > 1 else np.zeros(1)
    return {"u_rms": float(np.sqrt(np.mean(uw * uw))), "u_max": float(np.max(np.abs(uw))),
            "du_dt_mean": float(np.mean(rate))}


def contact(t: np.ndarray, f_true: np.ndarray, f_ref: np.ndarray, band: float) -> dict:
    target = float(f_ref[-1])
    touching = np.nonzero(f_true > 0.0)[0]
    if touching.size == 0:
        return {"contact_time": None, "overshoot": None, "settling_time": None, "target": target}
    k0 = int(touching[0])
    outside = np.nonzero(np.abs(f_true - f_ref) > band)[0]
    settled = None
    if outside.size == 0 or outside[-1] < len(t) - 1:
        settled = float(t[outside[-1] + 1]) if outside.size else float(t[0])
        if settled > float(t[-1]) - SETTLE_HOLD + 1e-12:  # inside the band only for the last instants
            settled = None
    return {"contact_time": float(t[k0]), "overshoot": float(max(0.0, np.max(f_true[k0:]) - target)),
            "settling_time": settled, "settling_after_contact": None if settled is None else settled - float(t[k0]),
            "target": target, "band": band}


TAIL = 2.0          # s, the end of a run in which persisting saturation marks a limit cycle
SETTLE_HOLD = 0.5   # s, how long the force must stay in its band before the run ends to count as settled
U_LIMIT = 10.0      # V, PI M-663 analog driver command range (docs/parameter-sources.md)


def limits(t: np.ndarray, u: np.ndarray, f_true: np.ndarray, window, u_limit: float = U_LIMIT) -> dict:
    at_limit = np.abs(u) >= u_limit * (1.0 - 1e-9)
    mask = window_mask(t, window)
    tail = t >= t[-1] - TAIL - 1e-12
    return {"u_limit": float(u_limit), "sat_fraction": float(np.mean(at_limit[mask])),
            "sat_fraction_tail": float(np.mean(at_limit[tail])), "tail_s": TAIL,
            "f_true_peak": float(np.max(f_true))}


def compute(result, window, settle_band=None) -> dict:
    t = result.time
    f_ref = result.column("reference.f_ref")
    out = {"window": list(window)}
    out["measured"] = tracking(t, result.column("plant.f"), f_ref, window)
    out["true"] = tracking(t, result.column("plant.f_true"), f_ref, window)
    out["effort"] = effort(t, result.column("controller.u"), window)
    out["limits"] = limits(t, result.column("controller.u"), result.column("plant.f_true"), window,
                           result.meta.get("u_limit", U_LIMIT))
    if settle_band is not None:
        out["contact"] = contact(t, result.column("plant.f_true"), f_ref, settle_band)
    for section in ("measured", "true", "effort", "limits"):
        for k, v in out[section].items():
            if not math.isfinite(v):
                raise ValueError(f"metric {section}.{k} is not finite")
    return out
