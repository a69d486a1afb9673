"""The tuner's objectives: a gain set scored over its training runs in a worker (`task_objective`), and the
client-side `Evaluator` that evaluates populations and caches every result. Three objectives (OBJECTIVES):

- nominal: the one training run's measured e_rms (PENALTY if it fails);
- robust: FAIL_STEP per failing run plus the worst measured e_rms of the others (min-max over the training set);
- constrained: the measured e_rms of the case set's `nominal` run, plus FAIL_STEP per failing run of the whole
  set (the nominal run and its constraint runs: other master orders, a zero first sample, modest plant
  variation, a slower S-curve, the approach with its overshoot cap), where a constraint run also fails when
  it is "degraded" (its true-force e_rms above DEGRADED x the nominal run's, the robustness suite's verdict):
  nominal accuracy subject to stability constraints."""
from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from usmforce.batch.sweep import canonical
from usmforce.batch.bundle import bundle_root, localize
from usmforce.batch.tasks import simulate_spec_fmus
from usmforce.tuning.space import bounds_for

PENALTY = 1.0  # N, objective of a failed or diverged run (10x the S-curve amplitude)


OVERSHOOT_CAP = 0.025  # N, robust and constrained objectives: a contact overshoot above a quarter of the 0.1 N task fails


FAIL_STEP = 0.1  # N per failing training run (robust, constrained): any failure costs more than every e_rms of a run that tracks


# -- the objective, in the workers -----------------------------------------------------------------
def case_failure(m: dict) -> str | None:
    """Why a completed training run fails the robust and constrained objectives (None: it does not)."""
    from usmforce.experiments.verdicts import F_RUNAWAY, SAT_TAIL
    lim = m["limits"]
    if lim["f_true_peak"] > F_RUNAWAY:
        return f"true force {lim['f_true_peak']:.3g} N beyond {F_RUNAWAY} N"
    if lim["sat_fraction_tail"] > SAT_TAIL:
        return f"limit cycle: {lim['sat_fraction_tail']:.0%} of the last {lim['tail_s']:g} s at the limit"
    c = m.get("contact")
    if c is not None and (c.get("overshoot") is None or c["overshoot"] > OVERSHOOT_CAP):
        return f"contact overshoot {c.get('overshoot')} N above the cap {OVERSHOOT_CAP} N"
    return None


OBJECTIVES = ("nominal", "robust", "constrained")
NOMINAL_CASE = "nominal"         # the constrained objective's scored run: the case of this id (Gauss-Seidel)
SCORED_RUN = f"{NOMINAL_CASE}/gauss-seidel"


def task_objective(payload, key: str, specs: list, gains: dict, objective: str = "nominal",
                   shipped: dict | None = None) -> dict:
    """Objective of one gain set over [(case id, core spec)] (OBJECTIVES): nominal, the single run's e_rms
    (PENALTY if it fails); robust, FAIL_STEP per failing run plus the worst e_rms of the others; constrained,
    the e_rms of the run SCORED_RUN (PENALTY if it fails to complete) plus FAIL_STEP per failing run of all of
    them: case_failure, or degraded (true-force e_rms above verdicts.DEGRADED x the scored run's). The runs go
    through the native FMUs in the master (simulate_spec_fmus: the pure cores' rows bit for bit): those of
    ./ssp/native, or with `payload` (a bundle, usmforce.batch.bundle) and `shipped` ({"system": its bundle path,
    a spec's controller_fmu: its bundle path}) those the bundle brought to this worker (a dask cluster)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: one of {OBJECTIVES}")
    system = None
    if payload is not None and shipped:
        root = bundle_root(payload)
        system = localize(shipped["system"], root)
        specs = [(cid, dict(spec, controller_fmu=localize(shipped[spec["controller_fmu"]], root))
                  if spec.get("controller_fmu") else spec) for cid, spec in specs]

    def run(spec, gains):
        return simulate_spec_fmus(spec, gains, system=system)
    t0 = time.perf_counter()
    cases, failures, worst, e_max, scored, true = {}, {}, 0.0, None, None, {}
    for cid, spec in specs:
        try:
            _, m = run(spec, gains)
        except Exception as exc:  # rejected gains, divergence, non-finite metrics
            failures[cid] = f"{type(exc).__name__}: {exc}"
            if objective == "nominal":
                break
            continue
        e = m["measured"]["e_rms"]
        cases[cid], true[cid] = e, m["true"]["e_rms"]
        why = case_failure(m) if objective != "nominal" else None
        if why is not None:
            failures[cid] = why
        elif e >= worst:
            worst, e_max = e, m["measured"]["e_max"]
        if objective == "constrained" and cid == SCORED_RUN:
            scored = (e, m["measured"]["e_max"], m["true"]["e_rms"])
    if objective == "constrained" and scored is not None:
        # a constraint run that tracks far worse than the nominal one fails too: the robustness suite's
        # "degraded" verdict (true-force e_rms above DEGRADED x the nominal's), e.g. a slow limit cycle that
        # stays below the saturation criterion of case_failure
        from usmforce.experiments.verdicts import DEGRADED
        for cid, e_true in true.items():
            if cid not in failures and e_true > DEGRADED * scored[2]:
                failures[cid] = f"degraded: true-force e_rms {e_true:.3g} N above {DEGRADED:g}x the nominal's"
    error = "; ".join(f"{c}: {w}" for c, w in failures.items()) or None
    if objective == "nominal":
        value = PENALTY if failures else worst
    elif objective == "robust":
        value = FAIL_STEP * len(failures) + worst
    else:
        worst, e_max = (PENALTY, None) if scored is None else scored[:2]   # None: the scored run did not complete
        value = FAIL_STEP * len(failures) + worst
    return {"objective": value, "e_rms": None if failures else worst, "e_max": None if failures else e_max,
            "error": error, "failed": len(failures), "cases": cases, "wall_s": time.perf_counter() - t0}


class Evaluator:
    """Maps search vectors to gains, evaluates populations in parallel, caches every result."""

    def __init__(self, law, spec, ex, cache: Path, echo=print, objective: str = "nominal", shipped: dict | None = None):
        """shipped: the bundle paths of the system and controller FMUs when `ex` ships a bundle (task_objective)."""
        self.law, self.spec, self.ex, self.cache, self.echo, self.objective = law, spec, ex, cache, echo, objective
        self.shipped = shipped
        self.bounds = bounds_for(law)
        self.names = [b[0] for b in self.bounds]
        # (the robust and nominal digests as before the constrained objective: their caches stay valid)
        key = {"specs": spec, "robust": objective == "robust"} if objective != "constrained" else \
            {"specs": spec, "objective": objective}
        self.spec_digest = hashlib.sha256(canonical(key).encode()).hexdigest()
        self.known = {}
        if cache.is_file():
            for line in cache.read_text().splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a kill
                    continue
                self.known[rec["key"]] = rec
        self.log = []          # every evaluation the optimiser asked for, in order
        self.reused = 0
        self.anchors = []      # (search vector, gains) of the starting points
        self.t0 = time.perf_counter()

    def search_bounds(self):
        return [(math.log10(lo), math.log10(hi)) if s == "log" else (lo, hi) for _, lo, hi, s in self.bounds]

    def to_gains(self, x) -> dict:
        for ax, gains in self.anchors:
            if np.allclose(np.asarray(x, float), ax, rtol=0.0, atol=1e-12):
                return dict(gains)  # a starting point's gains exactly (no log/exp round trip)
        out = {}
        for (name, lo, hi, s), v in zip(self.bounds, x):
            g = 10.0 ** float(v) if s == "log" else float(v)
            out[name] = min(max(g, lo), hi)
        return out

    def to_x(self, gains: dict) -> np.ndarray:
        return np.array([math.log10(gains[n]) if s == "log" else gains[n] for n, _, _, s in self.bounds])

    def _key(self, gains):
        return hashlib.sha256(f"{self.spec_digest}:{canonical(gains)}".encode()).hexdigest()[:20]

    def evaluate(self, gain_sets: list) -> list:
        keys = [self._key(g) for g in gain_sets]
        todo = {}
        for k, g in zip(keys, gain_sets):
            if k not in self.known and k not in todo:
                todo[k] = g
        self.reused += sum(1 for k in keys if k in self.known)
        if todo:
            with open(self.cache, "a") as fh:
                for k, res, err in self.ex.imap(task_objective, [(k, (k, self.spec, g, self.objective, self.shipped))
                                                                 for k, g in todo.items()]):
                    if err is not None:
                        res = {"objective": PENALTY, "e_rms": None, "e_max": None, "error": err}
                    rec = {"key": k, "gains": todo[k], **res}
                    self.known[k] = rec
                    fh.write(json.dumps(rec) + "\n")
                    fh.flush()
        out = []
        for k in keys:
            rec = self.known[k]
            self.log.append(rec)
            out.append(rec["objective"])
        return out

    def map(self, func, xs):
        """The map-like scipy's differential_evolution calls for a population (func unused:
        the population is evaluated by the executors, with the same objective)."""
        values = self.evaluate([self.to_gains(x) for x in xs])
        best = min(r["objective"] for r in self.log)
        el = time.perf_counter() - self.t0
        self.echo(f"  {len(self.log)} evaluations, best {self.objective} objective {best:.6f} N, "
                  f"{len(self.log) / el:.1f} evaluations/s"
                  + (f" ({self.reused} from the cache)" if self.reused else ""))
        return values

    def __call__(self, x):  # pragma: no cover - only used without workers
        return self.evaluate([self.to_gains(x)])[0]
