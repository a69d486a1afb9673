"""Fair auto-tuning: every controller's gains searched with one optimiser and the same budget.

`usmforce tune CONTROLLER --budget N [--objective robust|constrained|nominal] [--cases F.toml | --scenario S]
[--base S] [--out F.ssv]` searches the law's gains with scipy.optimize.differential_evolution and writes the best
as an SSP parameter set (`F.ssv`, applied after the SSD's `<LAW>_gains.ssv`, e.g. with a scenario's
`parameter_sets.controller = ["F.ssv"]`). Three objectives (usmforce.tuning.objective):

- robust (the default without --scenario; `--cases`, default scenarios/training/robust.toml): the worst case
  over a training set of perturbations (timing, kicks, plant variation, an approach from free space; a
  case set in the format of usmforce.studies.robust, distinct from the evaluation suite
  scenarios/robust/cases.toml). Each run scores its measured-force e_rms over its metrics
  window, unless it fails: an FMU/law error, a divergence, a limit cycle (more than
  verdicts.SAT_TAIL of its last 2 s at the actuator limit), a true force beyond verdicts.F_RUNAWAY,
  or a contact overshoot above OVERSHOOT_CAP. The objective is FAIL_STEP = 0.1 N per failing
  run plus the largest e_rms of the others: fewer failures always win, and among gain sets
  without failures the worst case decides. The FMUs' default gains are tuned this way
  (docs/tuning.md): they are swapped into hosts with unknown timing.
- constrained (`--objective constrained`; `--cases`, default scenarios/training/constrained.toml): the
  measured e_rms of the case set's `nominal` run (Gauss-Seidel) plus FAIL_STEP per failing run of the set,
  where a constraint run also fails when degraded (true-force e_rms above verdicts.DEGRADED x the nominal
  run's). The paper gain set (scenarios/tuned/paper/) is tuned this way: nominal accuracy under declared
  stability constraints. `--base S` runs a case set's cases on another training scenario (another plant).
- nominal (`--scenario S`): the measured-force e_rms of that one scenario (the paper's Table II
  metric), as the first tuning round did; kept to reproduce the nominal-tuned gain sets
  (scenarios/tuned/nominal/) and to show what the constraints cost.

Fairness: the same optimiser, settings and number of closed-loop simulations for every law.
- Population P = clip(N // 5, 5, 20) members for every law (not scipy's popsize x dimension,
  which would give a 9-gain law three times the evaluations of a 3-gain law), generations
  G = N // P - 1, so every law gets exactly P (G + 1) <= N simulations; tol = atol = 0 (no early
  stop), polish off (L-BFGS-B on a noisy e_rms would spend unbudgeted simulations), strategy
  best1bin, mutation (0.5, 1), recombination 0.7, seed fixed (`--seed`, default 1).
- Initial population: the starting gains (those the scenario would use: the law's table via the
  SSD's gains .ssv, then the scenario's overrides; clipped into the bounds) plus P - 1 Latin
  hypercube samples, so the result is never worse than the start.
- Gains spanning decades are searched on log10 scale (marked "log" below).
- Failed runs (a gain combination the law rejects, a diverged loop, non-finite metrics) score
  PENALTY = 1.0 N, ten times the paper's S-curve amplitude: worse than any run that tracks.
- Only the law-specific gains are tuned; the common parameters (nominal model, target
  impedance m_i, c_i, k_i, k_f, u_max, differentiator omega_d) stay as the scenario sets them,
  the same for all laws, so that the comparison is of the laws, not of the impedance targets.

Evaluation: every candidate's training runs go through the native FMUs in the project's master
(usmforce.batch.tasks.simulate_spec_fmus, the compiled loop), the one production engine; they give the pure
cores' rows bit for bit (tests/system/test_master.py, tests/native), and no CSV or plot is written per candidate.
The candidates of each generation run in parallel through the batch executors (local worker processes, or
`--scheduler` for a dask cluster, whose workers get the native system and the controller FMUs in a bundle).
The best gains are then re-run once as a co-simulation of the FMUs from the written .ssv (`<F stem>.check/`
beside it): its e_rms must equal the objective's; a difference means the built FMUs are older than the
controller sources (rebuild), and is reported.

Every evaluation is appended to `<F stem>.evals.jsonl` beside the .ssv as it finishes (keyed by the scenario's
parameters and the gains): an interrupted tuning run, restarted with the same command, replays
the evaluations it already has (same seed, same candidates) instead of recomputing them.
`<F>.tune.json` holds the summary (bounds, budget, start and best gains and objective).

Search bounds (SI units). Where the law's table gives a finite bound (rho in (0, 1)) it is
used, kept off the open ends; elsewhere the bounds are one decade either side of the design
values of controller_fmu (the "pre-tuning design values"), narrowed where physics limits. Where
a first tuning run ended at a bound, that bound was widened and every law was tuned again from
its design values (`--start <LAW>_design`) with the same budget (docs/tuning.md):

| law     | gain     | lo     | hi     | scale | reasoning                                                |
|---------|----------|--------|--------|-------|----------------------------------------------------------|
| BCITSMC | k_1      | 1e-3   | 0.3    | log   | s; manifold time constant: >= 1 sample, <= the 1 Hz S-curve's 0.25 s rise (was 0.1: reached) |
| BCITSMC | k_2      | 1e-3   | 1      | log   | design 0.05, about +-1.5 decades                         |
| BCITSMC | rho      | 0.1    | 0.98   | lin   | table: (0, 1) open; kept off the ends (hi was 0.9: reached) |
| BCITSMC | xi_1     | 10     | 1000   | log   | 1/s; design 100 +- decade; 1000 1/s = sampling rate      |
| BCITSMC | xi_2     | 10     | 1000   | log   | as xi_1                                                  |
| BCITSMC | lambda_1 | 25     | 25000  | log   | 1/s^2; design 2500 = (xi/2)^2, -2/+1 decades (lo was 250: reached) |
| BCITSMC | lambda_2 | 25     | 25000  | log   | as lambda_1                                              |
| BCITSMC | gamma    | 10     | 1e5    | log   | adaptation speed: design 1000 +- 2 decades (poorly known) |
| BCITSMC | K_s_max  | 1      | 100    | log   | N/s; design 20; >= K_s0 = 0.5                            |
| ITSMC   | k_1      | 1e-3   | 0.1    | log   | s; >= 1 sample, <= 0.1 s (not reached: tuned 0.02)        |
| ITSMC   | k_2      | 1e-3   | 1      | log   | as BCITSMC                                               |
| ITSMC   | rho      | 0.1    | 0.98   | lin   | as BCITSMC                                               |
| ITSMC   | Lambda   | 0      | 200    | lin   | 1/s; design 0 (exact reaching law); up to 1/(5 ms)       |
| ITSMC   | gamma    | 1      | 1e4    | log   | design 100 +- 2 decades                                  |
| ITSMC   | K_s_max  | 0.03   | 1      | log   | N; design 0.3 (friction + hysteresis + disturbance); >= K_s0 = 0.02, <= 10x the S-curve amplitude |
| ITSMC   | K_s0     | 1e-3   | 0.03   | log   | N; design 0.02; (41) adapts slowly, so the law runs on K_s0; hi = K_s_max's lo: every candidate admissible (searched since round 4) |
| SMCC    | k_s      | 0.5    | 50     | log   | N s/m; design 5 +- decade (sigma decays at 10..1000 1/s)  |
| SMCC    | d        | 1e-3   | 0.2    | log   | N; design 0.02; up to twice the S-curve amplitude        |
| SMCC    | alpha    | 0.1    | 80     | log   | 1/s; design 10, -2 decades (lo was 1: reached); below c_i/m_i so k_v = c_i/m_i - alpha > 0 |
| PIDC    | K_P      | 2e3    | 2e5    | log   | V/m; design 2e4 +- decade                                 |
| PIDC    | K_I      | 2e4    | 2e6    | log   | V/(m s); design 2e5 +- decade                             |
| PIDC    | K_D      | 5      | 1500   | log   | V s/m; design 150, -1.5/+1 decades (hi was 500: nearly reached) |
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usmforce import paths
from usmforce.files import atomic_write_bytes, check_replaceable, results_lock
from usmforce.batch.executors import executor
from usmforce.batch.tasks import loop_spec
from usmforce.experiments.scenario import ScenarioError
from usmforce.experiments.verdicts import DEGRADED
from usmforce.tuning.objective import (FAIL_STEP, NOMINAL_CASE, OBJECTIVES, OVERSHOOT_CAP, PENALTY,
                                      SCORED_RUN, Evaluator)
from usmforce.tuning.space import bounds_for, check_bounds, fmu_space, is_fmu, label, law_table, population

@dataclass
class TuneResult:
    law: str
    ssv: Path
    start_gains: dict
    start_objective: float
    best_gains: dict
    best_objective: float
    evaluations: int
    fmu_e_rms: float | None
    summary: dict


def write_ssv(law: str, gains: dict, path: Path) -> None:
    from lxml import etree
    from usmforce.ssp.write import ssv_tree
    tree = ssv_tree(f"{label(law)}_tuned", law_table(law), only=gains)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, etree.tostring(tree, pretty_print=True, xml_declaration=True, encoding="UTF-8"))


DEFAULT_CASES = {"robust": "robust.toml", "constrained": "constrained.toml"}   # under scenarios/training/


def objective_of(scenario, cases, objective: str | None) -> str:
    """The objective a tuning command asks for: `objective` if given, else nominal with a scenario, robust without."""
    if objective is None:
        return "nominal" if scenario is not None else "robust"
    if objective not in OBJECTIVES:
        raise ScenarioError(f"--objective {objective!r}: use one of {', '.join(OBJECTIVES)}")
    if objective == "nominal" and cases is not None:
        raise ScenarioError("--objective nominal tunes on one --scenario; --cases is for robust and constrained")
    if objective != "nominal" and scenario is not None:
        raise ScenarioError(f"--objective {objective} tunes on a case set (--cases); --scenario is for nominal")
    if objective == "nominal" and scenario is None:
        raise ScenarioError("--objective nominal needs the --scenario to tune on")
    return objective


def training_runs(law: str, scenario, cases, start_set, objective: str | None = None, base=None, ports=None):
    """(scenario for the FMU check, [(case id, core spec)], the objective, label of the training set).
    The constrained objective's case set must hold a case NOMINAL_CASE in Gauss-Seidel order: the scored run.
    base: another base scenario for the case set's cases (e.g. the training scenario on another plant); law: a
    registered law, or a controller FMU's path (usmforce.tuning.space.fmu_space; ports: its own names)."""
    from usmforce.experiments.scenario import load, resolve
    start = {"parameter_sets": {"controller": [start_set]}} if start_set is not None else {}
    if scenario is not None and cases is not None:
        raise ScenarioError("give --scenario (nominal objective) or --cases (robust, constrained), not both")
    if scenario is not None and base is not None:
        raise ScenarioError("--base sets the training scenario of a case set (--cases); with --scenario, tune that")
    objective = objective_of(scenario, cases, objective)
    if objective != "nominal":
        from usmforce.studies.robust import build_sweep, load_cases
        case_set = load_cases(Path(cases) if cases is not None else
                              paths.shipped_scenarios() / "training" / DEFAULT_CASES[objective])
        if base is not None:
            base = resolve(base)
        fmu = is_fmu(law)
        over = {"controller_fmu": law, **({"ports": dict(ports)} if ports else {})} if fmu else {"variant": law}
        sweep = build_sweep(case_set, [(label(law), {**over, **start})], base=base)
        for run in sweep.runs:
            if not fmu and run.scenario.controller_fmu is not None:
                raise ScenarioError(f"{case_set.path}: tuning runs the registered laws; drop 'controller_fmu'")
        specs = [(f"{r.params['case']}/{r.params['mode']}", loop_spec(r.scenario)) for r in sweep.runs]
        first = 0
        if objective == "constrained":
            scored = [i for i, (cid, _) in enumerate(specs) if cid == SCORED_RUN]
            if not scored:
                raise ScenarioError(f"{case_set.path}: the constrained objective scores the case "
                                    f"{NOMINAL_CASE!r} in Gauss-Seidel order; the set has none")
            first = scored[0]
        specs.insert(0, specs.pop(first))     # the scored run first: the FMU check re-runs it
        return sweep.runs[first].scenario, specs, objective, case_set.path
    try:
        sc_path = resolve(scenario)
    except ScenarioError:
        if str(scenario).endswith(".toml"):
            raise
        sc_path = resolve(f"{scenario}.toml")  # with_suffix would cut names like scurve_0.75Hz
    sc = load(sc_path)
    if sc.controller_fmu is not None:
        raise ScenarioError(f"{sc_path}: tuning runs the registered laws; drop 'controller_fmu'")
    if is_fmu(law):
        sc.controller_fmu, sc.ports = Path(law), dict(ports or {})
    else:
        sc.variant = law
    if start_set is not None:
        sc.parameter_sets = {**sc.parameter_sets,
                             "controller": list(sc.parameter_sets.get("controller", [])) + [start_set]}
    return sc, [("nominal", loop_spec(sc))], objective, sc_path


def start_gains(law: str, name: str, fallback: dict) -> dict:
    """The searched gains of a controller parameter set (.ssv path or resources name), clipped into
    the bounds; gains it does not set keep `fallback`'s values."""
    from usmforce.ssp.read import read_ssv
    path = Path(name) if str(name).endswith(".ssv") else paths.ssp_dir() / "resources" / f"{name}.ssv"
    if not path.is_file():
        raise ScenarioError(f"--start {name}: no such parameter set ({path})")
    values = read_ssv(path)
    return {n: min(max(float(values.get(n, fallback[n])), lo), hi) for n, lo, hi, _ in bounds_for(law)}


def tune(law: str, scenario: str | None = None, budget: int = 300, out=None, workers=None, scheduler=None,
         seed: int = 1, check_fmu: bool = True, echo=print, work_dir=None, start_set=None,
         cases=None, objective: str | None = None, base=None, tune_params=None,
         ports=None) -> TuneResult:
    """Tune `law` on the objective `objective` (OBJECTIVES; None: nominal with a `scenario`, else robust): robust
    and constrained over the training case set `cases` (default scenarios/training/<objective>.toml; its cases on
    the scenario `base` if given), nominal on `scenario`; writes `out` (.ssv) and `<out stem>.tune.json` beside it, the
    evaluation cache and the FMU check run into `work_dir` (default: the folder of `out`).
    start_set: a controller parameter set (a name in the system's resources, e.g. "BCITSMC_design",
    or an .ssv path) applied before the scenario's own overrides: the starting gains; or a list of
    them: the first is the start, the others' gains are further members of the initial population."""
    if is_fmu(law):   # a controller FMU from elsewhere: the parameters `tune_params` names, on its native loop
        law = fmu_space(law, tune_params)
    elif tune_params:
        raise ScenarioError(f"--tune: {law}'s search space is fixed (usmforce.tuning.space.BOUNDS); --tune is for a "
                            f"controller FMU")
    check_bounds(law)
    p, g = population(budget)
    starts = [start_set] if isinstance(start_set, str) or start_set is None else list(start_set)
    sc, specs, objective, sc_path = training_runs(law, scenario, cases, starts[0], objective, base, ports)
    spec = specs[0][1]
    if len(starts) > p:
        raise ScenarioError(f"--start: {len(starts)} starting sets, but the population has only {p} members")
    out, stem, work_stem = _output_paths(law, out, work_dir)
    with results_lock(out.parent, out.stem, f"usmforce tune {law}"):   # one tune per output at a time
        check_replaceable(Path(f"{work_stem}.check") / "tuned")       # the FMU check's folder: refused before the search
        start, clipped, start_in = _starting_gains(law, spec)
        what = {"robust": f"worst case of measured e_rms over {len(specs)} training runs of {sc_path.name}",
                "constrained": f"measured e_rms of {specs[0][0]} subject to {len(specs)} training runs of {sc_path.name}",
                "nominal": f"measured e_rms over {spec['window']} s of {sc_path.name}"}[objective]
        echo(f"tune {law}: {len(start)} gains, budget {budget} evaluations = population {p} x "
             f"{g + 1} generations ({p * (g + 1)} evaluations, {len(specs)} simulation(s) each), seed {seed}")
        if clipped:
            echo(f"  starting gains outside the search bounds, clipped: {clipped}")
        if not paths.native_built():
            raise ScenarioError("tuning runs the native FMUs in the master: run `usmforce build` first (./ssp/native)")
        payload, shipped = _shipped(specs, scheduler)
        ex = executor(workers, scheduler, payload)
        echo(f"  on {ex.description}; objective: {what} (native FMUs in the master)")
        t0 = time.perf_counter()
        try:
            ev = Evaluator(law, specs, ex, Path(f"{work_stem}.evals.jsonl"), echo, objective, shipped)
            res = _optimise(ev, law, p, g, seed, start_in, starts[1:])
        finally:
            ex.close()
        wall = time.perf_counter() - t0
        start_obj = ev.log[0]["objective"]  # member 0 of the initial population: the starting gains
        if ev.log[0]["gains"] != start_in:  # pragma: no cover - scipy changed its evaluation order
            raise RuntimeError("differential_evolution did not evaluate the starting gains first")
        best_rec = min(ev.log, key=lambda r: r["objective"])
        best = best_rec["gains"]
        if ev.to_gains(res.x) != best and res.fun < best_rec["objective"]:  # pragma: no cover - defensive
            best = ev.to_gains(res.x)
        write_ssv(law, best, out)
        summary = {
            "law": law, ("scenario" if objective == "nominal" else "cases"): str(sc_path),
            **({"base": str(base)} if base is not None else {}),
            "objective": OBJECTIVE_TEXT[objective],
            "training_runs": [cid for cid, _ in specs],
            "window": spec["window"], "engine": "native FMUs in the master (usmforce.batch.tasks.simulate_spec_fmus)",
            "optimiser":
                "scipy.optimize.differential_evolution best1bin, mutation (0.5, 1), recombination 0.7, tol 0, no polish",
            "budget": budget, "population": p, "generations": g + 1, "simulations": len(ev.log),
            "reused_from_cache": ev.reused, "seed": seed, "penalty": PENALTY,
            "failed_simulations": sum(1 for r in ev.log if r["error"]),
            "bounds": {n: {"lo": lo, "hi": hi, "scale": s} for n, lo, hi, s in bounds_for(law)},
            "start_sets": starts, "start_gains": start, "start_objective": start_obj, "best_gains": best,
            "best_objective": best_rec["objective"], "best_e_max": best_rec["e_max"],
            "best_cases": best_rec.get("cases"), "start_cases": ev.log[0].get("cases"), "wall_s": wall,
            "ssv": str(out),
        }
        fmu_e = _fmu_check(sc, out, work_stem, specs, best_rec, summary, echo) if check_fmu else None
        Path(f"{stem}.tune.json").write_text(json.dumps(summary, indent=2) + "\n")
        echo(f"{law}: objective {start_obj:.6f} N with the starting gains -> {best_rec['objective']:.6f} N tuned "
             f"({len(ev.log)} evaluations, {wall:.0f} s); wrote {out}")
        return TuneResult(law, out, start, start_obj, best, best_rec["objective"], len(ev.log), fmu_e, summary)


FAILS = f"limit cycle, divergence, error, contact overshoot > {OVERSHOOT_CAP} N"
OBJECTIVE_TEXT = {
    "robust": "robust: worst case of the measured e_rms [N] over the training runs that pass; each failing run "
              f"adds {FAIL_STEP} N ({FAILS})",
    "constrained": f"constrained: measured e_rms [N] of the nominal run ({NOMINAL_CASE}, Gauss-Seidel); each failing "
                   f"run of the set, the nominal one included, adds {FAIL_STEP} N ({FAILS}, or a true-force e_rms above "
                   f"{DEGRADED:g}x the nominal run's)",
    "nominal": "measured e_rms [N] over the metrics window"}


def _output_paths(law: str, out, work_dir) -> tuple:
    """(the .ssv to write, its stem for <stem>.tune.json, the stem of the evaluation cache and the FMU check)."""
    out = Path(out) if out else paths.results_dir("tuned", f"{label(law)}.ssv")
    if out.suffix != ".ssv":
        raise ScenarioError(f"--out {out}: the tuned parameter set is written as an .ssv file")
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(work_dir) if work_dir else out.parent     # everything of one tuning beside its .ssv
    work.mkdir(parents=True, exist_ok=True)
    return out, out.with_suffix(""), work / out.stem


def _starting_gains(law: str, spec: dict) -> tuple:
    """(the starting gains, those outside the search bounds, the starting gains clipped to the bounds)."""
    table = {v.name: v.start for v in law_table(law)}
    start = {n: float(spec["law"].get(n, table[n])) for n, *_ in bounds_for(law)}
    clipped = {n: start[n] for n, lo, hi, _ in bounds_for(law) if not lo <= start[n] <= hi}
    start_in = {n: min(max(start[n], lo), hi) for n, lo, hi, _ in bounds_for(law)}
    return start, clipped, start_in


def _shipped(specs: list, scheduler) -> tuple:
    """(payload, shipped) for the executor and the evaluations: on a dask cluster (`scheduler`) a bundle of the
    native system and the controller FMUs the specs name, and their paths in it (task_objective); locally
    nothing (the workers read ./ssp/native)."""
    if not scheduler:
        return None, None
    from usmforce.batch.bundle import Bundle
    from usmforce.experiments.scenario import system_of
    bundle = Bundle()
    shipped = {"system": bundle.system(str(system_of("native")))}
    for _, spec in specs:
        if spec.get("controller_fmu"):
            shipped[spec["controller_fmu"]] = bundle.file(spec["controller_fmu"])
    return bundle.payload(), shipped


def _optimise(ev, law: str, p: int, g: int, seed: int, start_in: dict, extra_starts: list):
    """differential_evolution from a Latin hypercube population whose member 0 is the starting gains and
    whose next members are the gains of the further starting sets."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc
    lo_hi = ev.search_bounds()
    unit = qmc.LatinHypercube(d=len(lo_hi), seed=seed).random(p)
    init = np.array([lo for lo, _ in lo_hi]) + unit * np.array([hi - lo for lo, hi in lo_hi])
    init[0] = ev.to_x(start_in)
    ev.anchors = [(init[0].copy(), start_in)]
    for i, extra in enumerate(extra_starts, 1):
        gains = start_gains(law, extra, start_in)
        init[i] = ev.to_x(gains)
        ev.anchors.append((init[i].copy(), gains))
    return differential_evolution(ev, lo_hi, init=init, maxiter=g, tol=0.0, atol=0.0, polish=False,
                                  updating="deferred", workers=ev.map, seed=seed, strategy="best1bin",
                                  mutation=(0.5, 1.0), recombination=0.7)


def _fmu_check(sc, out: Path, work_stem: Path, specs: list, best_rec: dict, summary: dict, echo):
    """The tuned gains re-run as an FMU co-simulation of the first training run; its e_rms must be the
    in-process one (else the built FMUs are not the sources). Recorded in summary["fmu_check"]."""
    fmu_e = check_with_fmus(sc, out, work_stem, echo)
    expect = best_rec["cases"][specs[0][0]] if best_rec.get("cases") else best_rec["objective"]
    summary["fmu_check"] = {"run": specs[0][0], "e_rms": fmu_e, "equal": fmu_e == expect,
                            "folder": f"{work_stem}.check"}
    if fmu_e is not None and fmu_e != expect:
        echo(f"  WARNING: the FMU co-simulation of {specs[0][0]} gives e_rms {fmu_e!r} N, the in-process loop "
             f"{expect!r} N: the built FMUs differ from the controller sources (rebuild)")
    return fmu_e


def check_with_fmus(sc, ssv: Path, stem: Path, echo):
    """Re-run the tuned gains as a co-simulation of the FMUs, from the written .ssv."""
    from usmforce.experiments.run import RunError, run_scenario
    check = Path(f"{stem}.check")
    from usmforce.ssp.read import read_ssv
    sc.parameter_sets = {**sc.parameter_sets, "controller": list(sc.parameter_sets.get("controller", [])) + [str(ssv)]}
    # the scenario's own overrides apply after parameter sets: drop those of the tuned gains (the
    # starting values), or they would replace the gains under test
    tuned_names = set(read_ssv(ssv))
    sc.overrides = {**sc.overrides,
                    "controller": {k: v for k, v in sc.overrides.get("controller", {}).items() if k not in tuned_names}}
    sc.name = "tuned"
    try:
        o = run_scenario(sc, check)
    except RunError as exc:
        echo(f"  FMU check failed: {exc}")
        return None
    e = o.metrics["measured"]["e_rms"]
    echo(f"  FMU co-simulation of the tuned gains: e_rms {e:.6f} N ({check / 'tuned'})")
    return e
