"""The constrained objective of usmforce.tuning.objective, from its definition (docs/tuning.md): the scored run's
measured e_rms plus FAIL_STEP per failing run, a run failing on case_failure or when degraded (true-force e_rms
above DEGRADED x the scored run's); PENALTY for the scored run when it does not complete. The runs are replaced by
synthetic metrics, so each case's verdict is known in advance."""
from __future__ import annotations

import pytest

from usmforce.experiments.verdicts import DEGRADED
from usmforce.tuning import objective as obj


def metrics(e, true, sat_tail=0.0, overshoot=None):
    m = {"measured": {"e_rms": e, "e_max": 3 * e}, "true": {"e_rms": true},
         "limits": {"f_true_peak": 0.2, "sat_fraction_tail": sat_tail, "tail_s": 2.0}}
    if overshoot is not None:
        m["contact"] = {"overshoot": overshoot}
    return m


RUNS = {
    "nominal/gauss-seidel": metrics(0.002, 0.001),
    "nominal/jacobi": metrics(0.0015, 0.0012),                       # the nominal case in the other order: a constraint
    "jacobi/jacobi": metrics(0.003, DEGRADED * 0.001 * 1.01),         # degraded: just above 3x the scored true e_rms
    "slow/jacobi": metrics(0.0025, DEGRADED * 0.001 * 0.99),          # just below: passes
    "b/gauss-seidel": metrics(0.004, 0.002, sat_tail=0.5),            # a limit cycle
    "approach/gauss-seidel": metrics(0.001, 0.0005, overshoot=obj.OVERSHOOT_CAP * 0.5),
}


@pytest.fixture
def fake_runs(monkeypatch):
    def run(spec, gains, system=None):
        if spec == "broken":
            raise ValueError("rejected")
        return None, RUNS[spec]
    monkeypatch.setattr(obj, "simulate_spec_fmus", run)


def test_the_constrained_objective_scores_the_gauss_seidel_nominal_run_and_counts_every_failure(fake_runs):
    specs = [(cid, cid) for cid in RUNS]
    r = obj.task_objective(None, "k", specs, {}, "constrained")
    assert r["failed"] == 2 and set(r["error"].split("; ")) == {
        f"jacobi/jacobi: degraded: true-force e_rms {DEGRADED * 0.001 * 1.01:.3g} N above {DEGRADED:g}x the nominal's",
        "b/gauss-seidel: limit cycle: 50% of the last 2 s at the limit"}
    assert r["objective"] == 2 * obj.FAIL_STEP + 0.002          # the Gauss-Seidel nominal run, not the Jacobi one
    # the same set scored by the robust objective: the worst passing e_rms (slow/jacobi's), the degraded run passes
    rob = obj.task_objective(None, "k", specs, {}, "robust")
    assert rob["failed"] == 1 and rob["objective"] == obj.FAIL_STEP + 0.003


def test_a_scored_run_that_does_not_complete_costs_the_penalty(fake_runs):
    specs = [("nominal/gauss-seidel", "broken"), ("slow/jacobi", "slow/jacobi")]
    r = obj.task_objective(None, "k", specs, {}, "constrained")
    assert r["failed"] == 1 and r["objective"] == obj.FAIL_STEP + obj.PENALTY and r["e_rms"] is None
