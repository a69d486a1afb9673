"""`usmforce robust`: every controller over a set of perturbations, in both master orders.

The perturbation set is a TOML file (default scenarios/robust/cases.toml, documented in
docs/robustness.md): a base scenario, the master orders to run every case in, and the cases,
each a scenario overlay with an `id` (a case that sets `mode` runs in that order only) plus `scale` (multiply the value the base would use),
`start = "static"` (plant.x0 = the static contact position (7) for the preload on the case's
membrane, so that a stiffness case measures stiffness, not a start kick) and `scenario` (the
case's own base scenario, e.g. the Fig. 7 approach).

The runs (controller x case x order) go through the batch machinery (usmforce.batch.sweep: parallel,
resumable, each finished run written at once). A finished run is reused only if its inputs are
unchanged: the scenario table and a digest of the FMUs and of the model sources; stale runs are
recomputed. Each run gets a verdict:

| verdict     | when                                                                                 |
|-------------|--------------------------------------------------------------------------------------|
| FMU error   | the run failed for another reason than a divergence (an FMU status, a rejected value) |
| diverged    | the plant left its travel or sensor range, a value became non-finite, or the true    |
|             | force exceeded F_RUNAWAY = 1 N (ten times the reference peak)                        |
| limit cycle | more than SAT_TAIL = 5 % of the samples of the last 2 s at the actuator limit        |
| degraded    | bounded, but the true-force e_rms exceeds DEGRADED = 3x the controller's nominal     |
|             | (the Gauss-Seidel nominal case), or a contact case that never settles into its band  |
| stable      | otherwise                                                                            |

The true-force e_rms (not the measured one) is compared, so that a case that scales the sensor
noise is judged by what the controller does, not by the noise it is shown; both are reported.
Outputs in the results folder: `robust.md` (tables), `robust.json` (every cell), `robust.png`
(the heat-map: controllers and orders x cases, coloured by verdict, true e_rms in mN written in
each cell), beside the batch's `batch.csv`/`batch.md` and `runs/`.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from usmforce import paths
from usmforce.files import atomic_write_text, results_lock
from usmforce.studies.robust_report import heatmap, markdown
from usmforce.experiments.verdicts import DEGRADED, F_RUNAWAY, SAT_TAIL, verdict
from usmforce.batch.sweep import Axis, Run, Sweep
from usmforce.batch.results import table_rows
from usmforce.batch.runner import run_sweep
from usmforce.experiments.scenario import (KEYS, ScenarioError, absolutize, base_path, from_dict, load_raw, load_with_base,
                                           merge, system_of, with_flavour)

ORDERS = ("gauss-seidel", "jacobi")
_SUITE_KEYS = {"base", "orders", "screen", "case"}
_CASE_EXTRA = {"id", "description", "scale", "start", "scenario"}


@dataclass
class Case:
    id: str
    description: str = ""
    overlay: dict = field(default_factory=dict)
    scale: dict = field(default_factory=dict)
    start: str | None = None
    scenario: Path | None = None


@dataclass
class CaseSet:
    path: Path
    base: Path
    orders: tuple
    screen: tuple
    cases: list

    def pick(self, ids) -> list:
        known = {c.id: c for c in self.cases}
        bad = [i for i in ids if i not in known]
        if bad:
            raise ScenarioError(f"{self.path}: no case {bad[0]!r}; cases: {', '.join(known)}")
        return [known[i] for i in ids]


def default_cases() -> Path:
    """The shipped perturbation set, scenarios/robust/cases.toml."""
    return paths.shipped_scenarios() / "robust" / "cases.toml"


def load_cases(path=None) -> CaseSet:
    """A perturbation set (default: the shipped scenarios/robust/cases.toml)."""
    path, raw = load_with_base(default_cases() if path is None else path, _SUITE_KEYS, "robust")
    orders = raw.get("orders", list(ORDERS))
    if not isinstance(orders, list) or not orders or any(o not in ORDERS for o in orders):
        raise ScenarioError(f"{path}: key 'orders': a non-empty list of {', '.join(map(repr, ORDERS))}, got {orders!r}")
    cases, seen = [], set()
    for i, c in enumerate(raw.get("case", [])):
        where = f"{path}: case[{i}]"
        if not isinstance(c, dict) or not isinstance(c.get("id"), str) or not c["id"]:
            raise ScenarioError(f"{where}: each case needs an 'id' string")
        where = f"{path}: case {c['id']!r}"
        if c["id"] in seen:
            raise ScenarioError(f"{where}: repeated id")
        seen.add(c["id"])
        bad = sorted(k for k in c if k not in _CASE_EXTRA and (k not in KEYS or k in ("base", "name")))
        if bad:
            raise ScenarioError(f"{where}: {bad[0]!r} is not a case key (scenario keys except base, name; "
                                f"or {', '.join(sorted(_CASE_EXTRA))})")
        if "mode" in c and c["mode"] not in ORDERS:
            raise ScenarioError(f"{where}: key 'mode': {c['mode']!r}; use {' or '.join(map(repr, ORDERS))}")
        scale = c.get("scale", {})
        if not isinstance(scale, dict):
            raise ScenarioError(f"{where}: key 'scale': expected a table \"component.parameter\" = factor")
        for key, factor in scale.items():
            comp, dot, name = key.partition(".")
            if not dot or comp not in ("plant", "controller", "reference") or not name:
                raise ScenarioError(f"{where}: scale key {key!r}: write it as 'plant.<parameter>' "
                                    f"(or controller./reference.)")
            if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not (math.isfinite(factor)
                                                                                        and factor > 0):
                raise ScenarioError(f"{where}: scale {key!r}: the factor must be a positive number, got {factor!r}")
        if c.get("start") not in (None, "static"):
            raise ScenarioError(f"{where}: key 'start': only \"static\" (the static contact position (7)), "
                                f"got {c['start']!r}")
        body = {k: v for k, v in c.items() if k not in _CASE_EXTRA}
        absolutize(body, path)
        scen = None
        if "scenario" in c:
            if not isinstance(c["scenario"], str):
                raise ScenarioError(f"{where}: key 'scenario': expected the path of a scenario")
            scen = (path.parent / c["scenario"]).resolve()
        cases.append(Case(c["id"], str(c.get("description", "")), body, dict(scale), c.get("start"), scen))
    if not cases:
        raise ScenarioError(f"{path}: no [[case]] tables")
    screen = raw.get("screen", [])
    out = CaseSet(path, base_path(path, raw["base"]), tuple(orders), tuple(screen), cases)
    out.pick(screen)
    return out


def controller_overlay(spec: str, gains: str | None = None) -> tuple:
    """(label, scenario overlay) of a registered law name or a controller FMU path; gains: a named gain set
    (a folder of scenarios/tuned/, e.g. "paper"), whose <LAW>.ssv a registered law's runs apply."""
    from usmforce.controllers import LAWS
    if spec in LAWS:
        if gains is None:
            return spec, {"variant": spec}
        ssv = paths.shipped_scenarios() / "tuned" / gains / f"{spec}.ssv"
        if not ssv.is_file():
            raise ScenarioError(f"--gains {gains}: no gain set {ssv} for {spec}")
        return spec, {"variant": spec, "parameter_sets": {"controller": [str(ssv)]}}
    p = Path(spec)
    if p.suffix == ".fmu":
        if not p.is_file():
            raise ScenarioError(f"controller FMU {p}: no such file")
        return p.stem, {"controller_fmu": str(p.resolve())}
    raise ScenarioError(f"controller {spec!r}: neither a registered law ({', '.join(LAWS)}) nor an .fmu file")


def resolved_parameters(sc) -> dict:
    """role -> {parameter: value} as the scenario's run would set them (overrides, parameter
    sets, the SSD's bindings, the FMUs' start values): one reading of the system."""
    from usmforce.experiments.provenance import parameters
    from usmforce.experiments.run import scenario_specs, system_roles
    from usmforce.ssp.read import SspFolder
    with SspFolder(sc.system) as folder:
        roles = system_roles(sc, folder)[1]
        by_name = {s.name: parameters(s) for s in scenario_specs(sc, folder, roles)}
    return {role: by_name[name] for role, name in roles.items()}


def _apply_case(raw: dict, case: Case, where: str, cache: dict) -> dict:
    """The run's scenario table: scaled values and the static start written as overrides. `cache`
    holds the resolved parameters per system, controller and overrides (the master order, which
    the case adds, does not change them)."""
    raw = json.loads(json.dumps(raw))
    if not case.scale and case.start is None:
        return raw
    key = json.dumps({k: raw.get(k) for k in ("system", "variant", "controller_fmu", "parameter_sets",
                                              "plant", "controller", "reference")}, sort_keys=True)
    if key not in cache:
        cache[key] = resolved_parameters(from_dict(raw, where))
    values = {comp: dict(v) for comp, v in cache[key].items()}
    for name_key, factor in case.scale.items():
        comp, _, name = name_key.partition(".")
        if not isinstance(values.get(comp, {}).get(name), (int, float)):
            raise ScenarioError(f"{where}: cannot scale {name_key}: the system has no such parameter")
        values[comp][name] = raw.setdefault(comp, {})[name] = values[comp][name] * float(factor)
    if case.start == "static":
        from usmforce.plant.stage import static_position
        plant = values["plant"]
        raw.setdefault("plant", {})["x0"] = static_position(values["reference"]["preload"], plant["k_e"],
                                                            plant["n"], plant["x_e"])  # (7)
    return raw


def _rid(*parts) -> str:
    return re.sub(r"[^A-Za-z0-9._+=-]+", "-", "-".join(parts))


def build_sweep(cases: CaseSet, controllers: list, picked=None, base: Path | None = None,
                stop_time: float | None = None, flavour: str | None = None) -> Sweep:
    """The runs controller x case x order as a batch Sweep (axes controller, case, mode).

    controllers: [(label, overlay)]; picked: the cases (default all); base: another base
    scenario for cases without their own; stop_time: shorten every run (the window follows);
    flavour: the FMUs' flavour ("python", "native", "auto"; None: as the scenarios say)."""
    picked = cases.cases if picked is None else picked
    base_raw = load_raw(base or cases.base)
    base_raw.pop("name", None)
    runs = []
    resolved = {}
    for label, over in controllers:
        for case in picked:
            raw0 = load_raw(case.scenario) if case.scenario else base_raw
            raw0 = dict(raw0)
            raw0.pop("name", None)
            for order in ([case.overlay["mode"]] if "mode" in case.overlay else cases.orders):
                rid = _rid(label, case.id, "gs" if order == "gauss-seidel" else "jacobi")
                where = f"{cases.path}: case {case.id!r}, controller {label}, {order}"
                table = merge(raw0, {**over, **case.overlay, "mode": order})
                if stop_time is not None:
                    w = table.get("metrics_window", [2.0, table.get("stop_time", 10.0)])
                    table["stop_time"] = stop_time
                    table["metrics_window"] = [min(w[0], stop_time / 2), stop_time]
                table = with_flavour(_apply_case(table, case, where, resolved), flavour, where)
                table["name"] = rid
                sc = from_dict(table, where)
                runs.append(Run(rid, {"controller": label, "case": case.id, "mode": order}, table, sc))
    axes = [Axis("controller", [], [c[0] for c in controllers]), Axis("case", [], [c.id for c in picked]),
            Axis("mode", [], list(cases.orders))]
    return Sweep(cases.path, "robust", f"robustness suite ({len(picked)} cases x {len(cases.orders)} orders)",
                 axes, runs)


def cells(sweep: Sweep, out: Path) -> list:
    """One dict per run: controller, case, mode, verdict and the numbers it rests on."""
    rows = {r["id"]: r for r in table_rows(sweep, out)}
    metrics = {}
    for run in sweep.runs:
        mpath = out / "runs" / run.id / "metrics.json"
        metrics[run.id] = json.loads(mpath.read_text()) if mpath.is_file() else None
    nominal = {}
    for run in sweep.runs:
        m = metrics[run.id]
        if run.params["case"] == "nominal" and run.params["mode"] == "gauss-seidel" and m is not None:
            nominal[run.params["controller"]] = m["true"]["e_rms"]
    out_cells = []
    for run in sweep.runs:
        m, row = metrics[run.id], rows[run.id]
        if row["status"] == "missing":
            continue
        cell = {"id": run.id, **run.params, "verdict": verdict(m, row.get("error") or None,
                                                               nominal.get(run.params["controller"])),
                "error": row.get("error") or None}
        if m is not None:
            cell.update(e_rms=m["measured"]["e_rms"], e_max=m["measured"]["e_max"], e_rms_true=m["true"]["e_rms"],
                        sat_fraction=m["limits"]["sat_fraction"], sat_fraction_tail=m["limits"]["sat_fraction_tail"],
                        f_true_peak=m["limits"]["f_true_peak"])
            if m.get("contact"):
                cell.update(overshoot=m["contact"].get("overshoot"), settling_time=m["contact"].get("settling_time"))
        out_cells.append(cell)
    return out_cells


@dataclass
class RobustResult:
    out: Path
    cells: list
    summary: object


def run_robust(controllers=None, cases_file=None, only=None, workers=None, scheduler=None,
               out=None, echo=print, base=None, stop_time=None, plots=True, title=None,
               flavour: str | None = "auto", gains: str | None = None) -> RobustResult:
    """Every controller over the cases in both orders into out (default results/robust/<native|fmu>/,
    results/robust/<...>_<gains>/ with a gain set). flavour: the FMUs ("python", "native", "auto" = native when
    built; None: as the scenarios say); gains: a named gain set for the registered laws (controller_overlay)."""
    from usmforce.controllers import LAWS
    cases = load_cases(cases_file)
    picked = cases.pick(only) if only else cases.cases
    ctrl = [controller_overlay(c, gains) for c in (controllers or list(LAWS))]
    labels = [c[0] for c in ctrl]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"controllers with the same name: {labels}")
    sweep = build_sweep(cases, ctrl, picked, base, stop_time, flavour)
    native = all(Path(r.scenario.system) == system_of("native") for r in sweep.runs)
    folder = ("native" if native else "fmu") + (f"_{gains}" if gains else "")
    out = Path(out) if out else paths.results_dir("robust", folder)
    with results_lock(out, None, "usmforce robust"):
        return _robust_locked(sweep, out, workers, scheduler, echo, labels, picked, cases, native, title, plots)


def _robust_locked(sweep, out, workers, scheduler, echo, labels, picked, cases, native, title, plots) -> RobustResult:
    summary = run_sweep(sweep, out, workers, scheduler, echo, plots=False)
    found = cells(sweep, out)
    case_ids = [c.id for c in picked]
    title = title or f"Robustness: {len(labels)} controllers x {len(case_ids)} cases x {len(cases.orders)} orders"
    md = markdown(found, labels, case_ids, cases.orders, title)
    atomic_write_text(out / "robust.md", md)
    atomic_write_text(out / "robust.json", json.dumps({"cases_file": str(cases.path), "native": native,
                                                 "thresholds": {"degraded_x_nominal": DEGRADED,
                                                                "sat_tail_fraction": SAT_TAIL,
                                                                "f_runaway_N": F_RUNAWAY},
                                                 "cells": found}, indent=2) + "\n")
    if plots:
        heatmap(found, labels, case_ids, cases.orders, out / "robust.png", title)
    return RobustResult(out, found, summary)
