"""The robustness suite (usmforce.studies.robust), the kicks every law must survive, and the tuner's
robust objective.

Verdicts are checked against their definitions on hand-made metrics; the case machinery against
eq. (7) and the resolved parameter values; the kick tests against each law's own unkicked run;
the tuner's objective against an independent recomputation from the runs' metrics.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from usmforce.controllers import LAWS
from usmforce.plant.stage import static_position
from conftest import ROOT, SSP_DIR, cores_spec_run
from usmforce.studies import robust
from usmforce.experiments import verdicts
from usmforce.batch.tasks import loop_spec, simulate_spec_fmus
from usmforce.experiments.scenario import ScenarioError, load, resolve
from usmforce.tuning.objective import FAIL_STEP, OVERSHOOT_CAP, case_failure, task_objective


def _metrics(e_true=1e-3, sat_tail=0.0, peak=0.15, contact=None):
    m = {"measured": {"e_rms": e_true, "e_max": 3 * e_true}, "true": {"e_rms": e_true, "e_max": 3 * e_true},
         "limits": {"sat_fraction": sat_tail, "sat_fraction_tail": sat_tail, "f_true_peak": peak, "tail_s": 2.0,
                    "u_limit": 10.0}}
    if contact is not None:
        m["contact"] = contact
    return m


@pytest.mark.parametrize("metrics,error,verdict", [
    (_metrics(), None, "stable"),
    (_metrics(e_true=2.9e-3), None, "stable"),                 # below 3x the 1 mN nominal
    (_metrics(e_true=3.1e-3), None, "degraded"),
    (_metrics(sat_tail=0.06), None, "limit cycle"),
    (_metrics(sat_tail=0.04), None, "stable"),
    (_metrics(peak=1.2), None, "diverged"),
    (_metrics(contact={"overshoot": 0.01, "settling_time": None}), None, "degraded"),
    (None, "FMU 'plant' (USMPlant.fmu): fmi2DoStep failed: diverged: position x = 0.0096 m", "diverged"),
    (None, "FMU 'controller' produced a non-finite u = nan at t = 1 s", "diverged"),
    (None, "FMU 'controller': fmi2DoStep returned fmi2Error", "FMU error"),
])
def test_verdicts_follow_their_definitions(metrics, error, verdict):
    assert verdicts.verdict(metrics, error, 1e-3) == verdict


def test_the_shipped_case_set_covers_what_it_documents():
    cases = robust.load_cases()
    ids = [c.id for c in cases.cases]
    assert cases.orders == ("gauss-seidel", "jacobi")
    for needed in ("nominal", "delay1", "delay2", "zero_start", "dropout", "approach", "b_x0.5", "b_x2", "m_x0.5",
                   "m_x2", "c_x0.5", "c_x2", "friction_x2", "k_e_x0.25", "k_e_x4", "noise_x3", "step_0.5ms",
                   "step_2ms", "scurve_2Hz", "seed1", "seed2"):
        assert needed in ids
    assert set(cases.screen) <= set(ids)


def test_a_stiffness_case_starts_at_rest_at_the_preload_and_scales_damping_with_stiffness():
    cases = robust.load_cases()
    sweep = robust.build_sweep(cases, [("BCITSMC", {"variant": "BCITSMC"})], cases.pick(["k_e_x4", "b_x0.5"]))
    by = {r.params["case"]: r for r in sweep.runs if r.params["mode"] == "jacobi"}
    plant = loop_spec(by["k_e_x4"].scenario)["plant"]
    nominal = loop_spec(load(resolve("paper/base")))["plant"]
    assert plant["k_e"] == 4 * nominal["k_e"] and plant["c_e"] == 4 * nominal["c_e"]
    assert plant["x0"] == static_position(0.05, plant["k_e"], plant["n"], plant["x_e"])  # (7)
    from usmforce.plant.stage import USMStage
    assert USMStage(plant).f_true == pytest.approx(0.05, rel=1e-12)  # at rest in contact at the preload
    b = loop_spec(by["b_x0.5"].scenario)["plant"]
    assert b["b"] == 0.5 * nominal["b"] and b["x0"] == nominal["x0"]
    assert by["k_e_x4"].scenario.mode == "jacobi"


@pytest.mark.parametrize("text,words", [
    ('base = "../paper/base.toml"\n[[case]]\nid = "a"\nfoo = 1\n', "'foo' is not a case key"),
    ('base = "../paper/base.toml"\n[[case]]\nid = "a"\n[[case]]\nid = "a"\n', "repeated id"),
    ('base = "../paper/base.toml"\n[[case]]\nid = "a"\nscale = { b = 2.0 }\n', "scale key 'b'"),
    ('base = "../paper/base.toml"\n[[case]]\nid = "a"\nscale = { "plant.b" = -1.0 }\n', "positive number"),
    ('base = "../paper/base.toml"\n[[case]]\nid = "a"\nstart = "moving"\n', "key 'start'"),
    ('base = "../paper/base.toml"\nscreen = ["b"]\n[[case]]\nid = "a"\n', "no case 'b'"),
    ('base = "../paper/base.toml"\norders = ["leapfrog"]\n[[case]]\nid = "a"\n', "key 'orders'"),
    ('[[case]]\nid = "a"\n', "key 'base'"),
])
def test_bad_case_files_name_the_problem(tmp_path, text, words):
    path = tmp_path / "cases.toml"
    path.write_text(text.replace("../paper/base.toml", str(resolve("paper/base"))))
    with pytest.raises(ScenarioError, match=words):
        robust.load_cases(path)


def test_the_suite_runs_resumes_and_recomputes_stale_runs(tmp_path):
    cases = tmp_path / "cases.toml"
    cases.write_text(f'base = "{resolve("paper/base")}"\n[[case]]\nid = "nominal"\nstop_time = 3.0\n'
                     f'metrics_window = [1.0, 3.0]\n[[case]]\nid = "dropout"\nstop_time = 3.0\n'
                     f'metrics_window = [1.0, 3.0]\ndropout = [1.5]\n')
    r = robust.run_robust(["BCITSMC"], cases, workers=1, out=tmp_path / "out", echo=lambda *a: None)
    assert {(c["case"], c["mode"]) for c in r.cells} == {(c, o) for c in ("nominal", "dropout")
                                                         for o in ("gauss-seidel", "jacobi")}
    for c in r.cells:   # each verdict from the run's own metrics, as defined
        m = json.loads((r.out / "runs" / c["id"] / "metrics.json").read_text())
        nominal = next(x for x in r.cells if x["case"] == "nominal" and x["mode"] == "gauss-seidel")
        assert c["verdict"] == verdicts.verdict(m, None, nominal["e_rms_true"])
    doc = json.loads((r.out / "robust.json").read_text())
    assert doc["cells"] == r.cells and (r.out / "robust.png").stat().st_size > 10_000
    md = (r.out / "robust.md").read_text()
    assert "| BCITSMC | jacobi |" in md and "| dropout |" in md
    stamp = {c["id"]: json.loads((r.out / "runs" / c["id"] / "run.json").read_text())["computed"] for c in r.cells}
    again = robust.run_robust(["BCITSMC"], cases, workers=1, out=tmp_path / "out", echo=lambda *a: None)
    assert again.summary.ran == 0 and again.cells == r.cells
    # a finished run computed from another build of an FMU is recomputed, not reused
    info = r.out / "runs" / r.cells[0]["id"] / "run.json"
    doc = json.loads(info.read_text())
    fmu = next(k for k in doc["files"] if k.endswith("USMPlant.fmu"))   # the FMUs a run reads are recorded
    doc["files"][fmu] = "0" * 64
    info.write_text(json.dumps(doc))
    third = robust.run_robust(["BCITSMC"], cases, workers=1, out=tmp_path / "out", echo=lambda *a: None)
    assert third.summary.ran == 1
    assert json.loads(info.read_text())["computed"] != stamp[r.cells[0]["id"]]


# -- kicks: one bad sample must not lock any law into a limit cycle ---------------------------------
def _run(law, mode, **kick):
    """The check scenario with a kick, on the native FMUs in the master (the cores' rows bit for bit, five times
    faster: test_the_tuners_objective_is_the_same_on_the_cores_and_on_the_native_fmus)."""
    sc = load(resolve("check/standard"))
    sc.variant, sc.mode = law, mode
    for k, v in kick.items():
        setattr(sc, k, v)
    spec = loop_spec(sc)
    result, m = simulate_spec_fmus(spec, system=SSP_DIR / "native")
    t = result.time
    e = result.column("plant.f_true") - result.column("reference.f_ref")
    late = t >= 4.0
    return float(np.sqrt(np.mean(e[late] ** 2))), m


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_recovers_from_a_bad_sample_with_its_default_gains(law, mode):
    """Issue 12: a sensor sample read as 0 at t = 3 s, or every input at 0 at the first
    exchange; one second later the law tracks within 2x its own unkicked error (true force,
    4-6 s), with no sample at the actuator limit in the last 2 s."""
    nominal, _ = _run(law, mode)
    for kick in ({"dropout": (3.0,)}, {"zero_start": True}):
        e, m = _run(law, mode, **kick)
        assert e < 2.0 * nominal, (kick, e, nominal)
        assert m["limits"]["sat_fraction_tail"] == 0.0, kick


# -- the tuner's robust objective --------------------------------------------------------------------
def test_the_robust_objective_counts_failures_and_takes_the_worst_case_of_the_rest():
    from usmforce.tuning.tune import training_runs
    _, specs, objective, _ = training_runs("FPI", None, None, None)
    assert objective == "robust" and len(specs) > 5
    nominal_fpi = {"K_P": 273.2442114327783, "K_I": 4448.828456558891}  # scenarios/tuned/nominal/FPI.ssv
    picked = [s for s in specs if s[0] in ("gs/gauss-seidel", "jacobi/jacobi", "jacobi_approach/jacobi")]
    res = task_objective(None, "k", picked, nominal_fpi, objective="robust")
    # recompute from the runs themselves: Gauss-Seidel tracks, Jacobi limit-cycles, the approach overshoots
    seen = {}
    for cid, spec in picked:
        _, m = cores_spec_run(spec, nominal_fpi)
        seen[cid] = (m["measured"]["e_rms"], case_failure(m))
    assert seen["gs/gauss-seidel"][1] is None
    assert seen["jacobi/jacobi"][1].startswith("limit cycle")
    assert seen["jacobi_approach/jacobi"][1] is not None
    assert res["failed"] == 2
    assert res["objective"] == 2 * FAIL_STEP + seen["gs/gauss-seidel"][0]
    assert res["cases"] == {c: v[0] for c, v in seen.items()}
    # the nominal objective is the single run's e_rms, as before
    one = task_objective(None, "k", picked[:1], nominal_fpi, objective="nominal")
    assert one["objective"] == seen["gs/gauss-seidel"][0] and one["failed"] == 0


def test_a_contact_overshoot_above_the_cap_fails_the_robust_objective():
    ok = _metrics(contact={"overshoot": OVERSHOOT_CAP * 0.99, "settling_time": 0.1})
    assert case_failure(ok) is None
    assert "overshoot" in case_failure(_metrics(contact={"overshoot": OVERSHOOT_CAP * 1.01, "settling_time": 0.1}))
    assert case_failure(_metrics(sat_tail=0.06)).startswith("limit cycle")
    assert "beyond" in case_failure(_metrics(peak=1.5))


def test_robust_tuning_on_a_tiny_budget_never_ends_worse_than_its_start(tmp_path):
    from usmforce.tuning.tune import training_runs, tune
    cases = tmp_path / "train.toml"
    cases.write_text(f'base = "{resolve("training/scurve_0.75Hz")}"\norders = ["gauss-seidel"]\n'
                     '[[case]]\nid = "gs"\nstop_time = 1.5\nmetrics_window = [0.5, 1.5]\n'
                     '[[case]]\nid = "jacobi"\nmode = "jacobi"\nstop_time = 1.5\nmetrics_window = [0.5, 1.5]\n')
    r = tune("FPI", None, 10, out=tmp_path / "FPI.ssv", workers=1, cases=cases, check_fmu=False,
             echo=lambda *a: None, work_dir=tmp_path, start_set="FPI_design")
    assert r.evaluations == 10 and r.best_objective <= r.start_objective
    # the objective written for the best gains, recomputed from the two runs
    _, specs, _, _ = training_runs("FPI", None, cases, None)
    scores = []
    for _, spec in specs:
        _, m = cores_spec_run(spec, r.best_gains)
        scores.append((m["measured"]["e_rms"], case_failure(m)))
    failed = [e for e, why in scores if why is not None]
    assert r.best_objective == FAIL_STEP * len(failed) + max([e for e, why in scores if why is None], default=0.0)
    summary = json.loads((tmp_path / "FPI.tune.json").read_text())
    assert summary["training_runs"] == ["gs/gauss-seidel", "jacobi/jacobi"]
    assert summary["start_sets"] == ["FPI_design"]


def _cores_objective(specs, gains):
    """The tuner's robust objective with every training run on the cores' oracle instead of the native FMUs."""
    import usmforce.tuning.objective as objective
    with pytest.MonkeyPatch().context() as m:
        m.setattr(objective, "simulate_spec_fmus", lambda spec, gains, system=None: cores_spec_run(spec, gains))
        return task_objective(None, "k", specs, gains, objective="robust")


def test_the_tuners_objective_is_the_same_on_the_cores_and_on_the_native_fmus(monkeypatch):
    """task_objective over the robust training runs with three gain sets (the defaults, the design
    values, and gains under which the runs fail): the per-run e_rms, the objective and the failures equal."""
    monkeypatch.chdir(ROOT)     # ./ssp/native: the checkout's native build
    from usmforce.tuning.tune import training_runs
    from usmforce.tuning.space import bounds_for
    _, specs, _, _ = training_runs("PIDC", None, None, None)
    specs = specs[:6]   # full length: the dropouts and the approach lie late in the runs
    names = [b[0] for b in bounds_for("PIDC")]
    import importlib
    from usmforce.controllers import LAWS
    law = importlib.import_module(LAWS["PIDC"].__module__)
    sets = [{}, {n: v.start for v in law.DESIGN_PARAMETERS for n in names if v.name == n},
            {"K_P": 2e5, "K_I": 2e6, "K_D": 5.0}]
    for gains in sets:
        a = _cores_objective(specs, gains)
        b = task_objective(None, "k", specs, gains, objective="robust")
        a.pop("wall_s"), b.pop("wall_s")
        assert a["cases"] == b["cases"] and a["objective"] == b["objective"], gains
        assert (a["error"] is None) == (b["error"] is None) and a["failed"] == b["failed"], (gains, a["error"], b["error"])
