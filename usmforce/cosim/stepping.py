"""The stepping loop (libcosim's "execution"): runs a usmforce.cosim.schedule.Schedule from t_0
to t_N, calling the observers (usmforce.cosim.observers).

Time comes from an integer counter, t_k = start + k step; the shared clock (the c_double every
bound fmi2DoStep reads) is set to t_k once per step. Step k: the schedule's `before` actions with
(t_k, t_k), the recorder's row k, the `after` actions with (t_k, t_{k+1}). The last point t_N runs
`before` and records row N only. The steps are cut into segments at the progress points and at
the special steps (inputs read as 0), so that inside a segment the loop tests nothing.
This is the reference loop; usmforce.cosim.native_loop runs the same segments in C (the same rows).
"""
from __future__ import annotations

from usmforce.fmi.fmu import FmuError


class Stopped(Exception):
    """The progress callback asked to stop after step `step - 1`: rows 0 .. step-1 are complete."""

    def __init__(self, step: int):
        super().__init__(f"stopped after step {step - 1}")
        self.step = step


class StepFailure(FmuError):
    """An FMI call or a finiteness check failed during step `step` (rows 0 .. step-1 are complete)."""

    def __init__(self, message: str, step: int):
        super().__init__(message)
        self.step = step


def segments(n_steps: int, special: dict, report_at) -> list:
    """[(first step, end step, special step?, report after it?)] covering steps 0 .. n_steps-1."""
    cuts = {0, n_steps} | {k + 1 for k in report_at if k < n_steps}
    cuts |= {c for k in special if k < n_steps for c in (k, k + 1)}
    cuts = sorted(cuts)
    report_at = set(report_at)
    return [(a, b, b == a + 1 and a in special, b - 1 in report_at) for a, b in zip(cuts, cuts[1:])]


def run(schedule, clock, start: float, step: float, n_steps: int, recorder, progress=None) -> None:
    """Steps 0 .. n_steps; raises StepFailure (with the step) if an FMU call fails."""
    sample = recorder.sample
    special = schedule.special
    plan = segments(n_steps, special, progress.points() if progress is not None else ())
    k = 0
    try:
        for a, b, is_special, report in plan:
            before, after = special[a] if is_special else (schedule.before, schedule.after)
            for k in range(a, b):
                t = start + k * step
                clock.value = t
                for act in before:
                    act(t, t)
                sample(k, t)
                t_next = start + (k + 1) * step
                for act in after:
                    act(t, t_next)
            if report and not progress.report(b - 1):
                raise Stopped(b)
        k = n_steps
        t = start + k * step
        clock.value = t
        for act in special[k][0] if k in special else schedule.before:
            act(t, t)
        sample(k, t)
    except FmuError as exc:
        raise StepFailure(str(exc), k) from None
