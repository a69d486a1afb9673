"""`usmforce sensitivity`: each plant feature switched on alone and scaled, against every law's errors.

The study is a TOML file (default scenarios/sensitivity/features.toml, documented in
docs/sensitivity.md and in the file's own comments):

| key      | meaning                                                                                |
|----------|----------------------------------------------------------------------------------------|
| base     | the base scenario (the full default plant: its runs are the `default` reference row)    |
| orders   | the master orders every run is run in                                                  |
| scales   | the scales of a feature that gives none                                                 |
| seeds    | the values of plant.seed a seed-dependent run is repeated for                          |
| seeded   | parameters whose effect depends on plant.seed: a run with any of them non-zero is seeded |
| [ideal]  | the ideal plant: `plant`/`controller` overrides on the base, and `match` = {"controller.X" = "plant.Y"} (X takes the ideal plant's Y: the nominal model) |
| [[feature]] | `id`, `description`, `parameters` ("component.name"), optional `on` = {"component.name" = value} and `scales` |

A feature's parameters at scale s are `off + s (on - off)` and every other parameter is the ideal
plant's: off is the parameter's value in the ideal system, on its value in the full default one
(the FMUs' defaults under `base`, read from the built system, never copied here) unless `on` gives
it. Both are resolved for each controller, so the laws' default gains and nominal models are what
the FMUs hold today. The rows: `ideal` (the ideal system), `default` (the base scenario as it is) and
every feature x scale. A seeded row runs once per seed and is reported as the mean and the min..max.

The runs (controller x row [x seed] x order) are built by the robustness suite's machinery
(usmforce.studies.robust.build_sweep: scenario tables, ids, the FMUs' flavour, a digest of the model
code) and run by the batch (parallel, resumable, stale runs recomputed, each run's metrics.json kept
in runs/). Each run gets the robustness verdict (limit cycle, diverged, FMU error; `degraded` needs
a nominal case and does not arise). Outputs: table.md (measured-force e_rms and e_max in mN per row,
law and order), sensitivity.json (the study, every run and every aggregated cell), sensitivity.png
(usmforce.studies.sensitivity_report), beside batch.csv/batch.md and runs/.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usmforce import paths
from usmforce.errors import unknown_keys
from usmforce.batch.runner import run_sweep
from usmforce.batch.sweep import Axis, Sweep
from usmforce.experiments.scenario import (ScenarioError, base_path, from_dict, load_raw, load_with_base, merge,
                                           system_of)
from usmforce.files import atomic_write_text, results_lock
from usmforce.studies.robust import (ORDERS, Case, CaseSet, build_sweep, cells, controller_overlay,
                                    resolved_parameters)
from usmforce.studies.sensitivity_report import figure, markdown

SEED = "plant.seed"
REFERENCE_ROWS = ("ideal", "default")
_STUDY_KEYS = {"base", "description", "orders", "scales", "seeds", "seeded", "ideal", "feature"}
_IDEAL_KEYS = {"description", "plant", "controller", "match"}
_FEATURE_KEYS = {"id", "description", "parameters", "on", "scales"}
_COMPONENTS = ("plant", "controller")


@dataclass
class Feature:
    id: str
    description: str
    parameters: tuple          # "component.name"
    on: dict                   # "component.name" -> value at scale 1 (else the default system's value)
    scales: tuple


@dataclass
class Study:
    path: Path
    base: Path
    description: str
    orders: tuple
    seeds: tuple
    seeded: tuple
    ideal: dict                # {"plant": {...}, "controller": {...}} overrides on the base
    match: dict                # "controller.X" -> "plant.Y"
    features: list


@dataclass
class Row:
    """One row of the study for one controller: its case ids (one per seed) and the values it sets."""
    feature: str               # a feature id, or "ideal" / "default"
    scale: float | None
    values: dict               # "component.name" -> value of the feature's parameters (empty for references)
    cases: list = field(default_factory=list)


def default_study() -> Path:
    """The shipped study, scenarios/sensitivity/features.toml."""
    return paths.shipped_scenarios() / "sensitivity" / "features.toml"


def _positive_numbers(where: str, key: str, value) -> tuple:
    if not isinstance(value, list) or not value or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0) for v in value):
        raise ScenarioError(f"{where}: key {key!r}: a non-empty list of positive numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _dotted(where: str, key: str, name) -> str:
    comp, dot, par = str(name).partition(".")
    if not isinstance(name, str) or not dot or comp not in _COMPONENTS or not par:
        raise ScenarioError(f"{where}: {key}: {name!r}: write parameters as 'plant.<name>' or 'controller.<name>'")
    return name


def load_study(path=None) -> Study:
    """A sensitivity study (default: the shipped scenarios/sensitivity/features.toml), checked key by key."""
    path, raw = load_with_base(default_study() if path is None else path, _STUDY_KEYS, "sensitivity")
    orders = raw.get("orders", list(ORDERS))
    if not isinstance(orders, list) or not orders or any(o not in ORDERS for o in orders):
        raise ScenarioError(f"{path}: key 'orders': a non-empty list of {', '.join(map(repr, ORDERS))}, got {orders!r}")
    scales = _positive_numbers(str(path), "scales", raw.get("scales", [0.5, 1.0, 2.0, 4.0]))
    seeds = raw.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0
                                                       for s in seeds) or len(set(seeds)) != len(seeds):
        raise ScenarioError(f"{path}: key 'seeds': a list of distinct whole numbers >= 0, got {seeds!r}")
    seeded = raw.get("seeded", [])
    if not isinstance(seeded, list):
        raise ScenarioError(f"{path}: key 'seeded': a list of 'plant.<name>', got {seeded!r}")
    seeded = tuple(_dotted(str(path), "seeded", s) for s in seeded)
    ideal = raw.get("ideal", {})
    if not isinstance(ideal, dict):
        raise ScenarioError(f"{path}: key 'ideal': expected a table")
    bad = sorted(set(ideal) - _IDEAL_KEYS)
    if bad:
        raise ScenarioError(f"{path}: ideal: {unknown_keys(bad, _IDEAL_KEYS)}")
    overrides = {}
    for comp in _COMPONENTS:
        table = ideal.get(comp, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{path}: ideal.{comp}: expected a table of parameter = value")
        overrides[comp] = dict(table)
    match = ideal.get("match", {})
    if not isinstance(match, dict):
        raise ScenarioError(f"{path}: ideal.match: expected a table \"controller.<name>\" = \"plant.<name>\"")
    for k, v in match.items():
        _dotted(str(path), "ideal.match", k)
        _dotted(str(path), f"ideal.match {k!r}", v)
    features, seen = [], set()
    for i, f in enumerate(raw.get("feature", [])):
        if not isinstance(f, dict) or not isinstance(f.get("id"), str) or not f["id"]:
            raise ScenarioError(f"{path}: feature[{i}]: each feature needs an 'id' string")
        where = f"{path}: feature {f['id']!r}"
        if f["id"] in seen or f["id"] in REFERENCE_ROWS:
            raise ScenarioError(f"{where}: repeated id (or a reference row's name: {', '.join(REFERENCE_ROWS)})")
        seen.add(f["id"])
        bad = sorted(set(f) - _FEATURE_KEYS)
        if bad:
            raise ScenarioError(f"{where}: {unknown_keys(bad, _FEATURE_KEYS)}")
        params = f.get("parameters")
        if not isinstance(params, list) or not params:
            raise ScenarioError(f"{where}: key 'parameters': a non-empty list of 'plant.<name>'/'controller.<name>'")
        params = tuple(_dotted(where, "parameters", p) for p in params)
        on = f.get("on", {})
        if not isinstance(on, dict):
            raise ScenarioError(f"{where}: key 'on': expected a table \"component.name\" = value")
        for k, v in on.items():
            if k not in params:
                raise ScenarioError(f"{where}: on: {k!r} is not one of the feature's parameters {list(params)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{where}: on: {k!r}: expected a number, got {v!r}")
        scales_f = _positive_numbers(where, "scales", f["scales"]) if "scales" in f else scales
        features.append(Feature(f["id"], str(f.get("description", "")), params, dict(on), scales_f))
    if not features:
        raise ScenarioError(f"{path}: no [[feature]] tables")
    return Study(path, base_path(path, raw["base"]), str(raw.get("description", "")), tuple(orders),
                 tuple(seeds), seeded, overrides, dict(match), features)


def _value(values: dict, key: str, where: str):
    comp, _, name = key.partition(".")
    v = values.get(comp, {}).get(name)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{where}: {key!r}: the system has no such numeric parameter")
    return v


def _not_here(values: dict, key: str, where: str) -> bool:
    """True for a controller parameter this controller lacks but a registered law has (FPI has no nominal
    model): the entry does not apply to it. A name no law has is an error naming the field."""
    comp, _, name = key.partition(".")
    if comp != "controller" or name in values["controller"]:
        return False
    import importlib
    from usmforce.controllers import LAWS
    if any(name in {v.name for v in importlib.import_module(law.__module__).PARAMETERS} for law in LAWS.values()):
        return True
    raise ScenarioError(f"{where}: {key!r}: neither this controller nor any registered law has such a parameter")


def expand(study: Study, overlay: dict, label: str) -> list:
    """The rows of the study for one controller (overlay: {"variant": law} or {"controller_fmu": path}),
    each with its cases (scenario overlays on the base): the ideal row, the default row, every feature x
    scale. The off and on values are read from the system the base scenario runs. A controller parameter
    the controller lacks (FPI's nominal model) leaves out the `match` entry and the feature for it."""
    base_raw = load_raw(study.base)
    base_raw.pop("name", None)
    where = f"{study.path} ({label})"
    default_raw = merge(base_raw, overlay)
    on_values = resolved_parameters(from_dict(default_raw, where))
    for comp, table in study.ideal.items():
        for name in table:
            _value(on_values, f"{comp}.{name}", f"{where}: ideal.{comp}")
    off_values = resolved_parameters(from_dict(merge(default_raw, {c: v for c, v in study.ideal.items() if v}), where))
    ideal = {c: dict(v) for c, v in study.ideal.items()}
    for target, source in study.match.items():
        if _not_here(off_values, target, f"{where}: ideal.match"):
            continue
        comp, _, name = target.partition(".")
        _value(off_values, target, f"{where}: ideal.match")
        off_values[comp][name] = ideal[comp][name] = _value(off_values, source, f"{where}: ideal.match {target!r}")
    for key in study.seeded:
        _value(on_values, key, f"{where}: seeded")

    def cases(row: Row, over: dict, values: dict) -> Row:
        seeded = any(_value(values, k, where) != 0 for k in study.seeded)
        stem = row.feature if row.scale is None else f"{row.feature}_x{row.scale:g}"
        if not seeded:
            row.cases.append(Case(stem, overlay=over))
            return row
        comp, _, name = SEED.partition(".")
        for s in study.seeds:
            row.cases.append(Case(f"{stem}_seed{s}", overlay=merge(over, {comp: {name: s}})))
        return row

    rows = [cases(Row("ideal", None, {}), {c: v for c, v in ideal.items() if v}, off_values),
            cases(Row("default", None, {}), {}, on_values)]
    for feat in study.features:
        fwhere = f"{where}: feature {feat.id!r}"
        if any([_not_here(off_values, k, f"{fwhere}: parameters") for k in feat.parameters]):
            continue
        off = {k: _value(off_values, k, f"{fwhere}: parameters") for k in feat.parameters}
        on = {k: feat.on.get(k, _value(on_values, k, f"{fwhere}: parameters")) for k in feat.parameters}
        if on == off:
            raise ScenarioError(f"{fwhere}: its parameters are the same on the ideal and the default system "
                                f"({on}): give their value at scale 1 in 'on'")
        for s in feat.scales:
            values = {k: off[k] + s * (on[k] - off[k]) for k in feat.parameters}
            over = {c: dict(v) for c, v in ideal.items()}
            full = {c: dict(v) for c, v in off_values.items()}
            for k, v in values.items():
                comp, _, name = k.partition(".")
                over[comp][name] = full[comp][name] = v
            rows.append(cases(Row(feat.id, s, values), {c: v for c, v in over.items() if v}, full))
    return rows


def build(study: Study, controllers: list, stop_time: float | None = None,
          flavour: str | None = None) -> tuple:
    """(Sweep of every run, {controller label: rows}): controller x row [x seed] x order, through
    the robustness suite's sweep builder."""
    runs, rows = [], {}
    for label, over in controllers:
        rows[label] = expand(study, over, label)
        caseset = CaseSet(study.path, study.base, study.orders, (), [c for r in rows[label] for c in r.cases])
        runs += build_sweep(caseset, [(label, over)], stop_time=stop_time, flavour=flavour).runs
    case_ids = list(dict.fromkeys(r.params["case"] for r in runs))
    axes = [Axis("controller", [], [c[0] for c in controllers]), Axis("case", [], case_ids),
            Axis("mode", [], list(study.orders))]
    return Sweep(study.path, "sensitivity", f"sensitivity study ({len(rows[controllers[0][0]])} rows x "
                 f"{len(study.orders)} orders)", axes, runs), rows


def aggregate(rows: dict, found: list, orders) -> list:
    """One cell per controller x row x order: the mean, min and max of the measured e_rms and e_max over
    the row's seeds, the number of runs and the verdicts other than stable."""
    by = {(c["controller"], c["case"], c["mode"]): c for c in found}
    out = []
    for label, mine in rows.items():
        for row in mine:
            for order in orders:
                got = [by[(label, c.id, order)] for c in row.cases if (label, c.id, order) in by]
                cell = {"controller": label, "feature": row.feature, "scale": row.scale, "values": row.values,
                        "mode": order, "runs": len(got),
                        "verdicts": sorted({c["verdict"] for c in got if c["verdict"] != "stable"})}
                for metric in ("e_rms", "e_max", "e_rms_true"):
                    vals = [c[metric] for c in got if c.get(metric) is not None]
                    cell[metric] = float(np.mean(vals)) if vals else None
                    cell[f"{metric}_min"] = min(vals) if vals else None
                    cell[f"{metric}_max"] = max(vals) if vals else None
                out.append(cell)
    return out


def title(study: Study, sweep: Sweep) -> str:
    """The figure's and the table's title: the plant, the scenario and the metrics window."""
    sc = sweep.runs[0].scenario
    ref = sweep.runs[0].raw.get("reference", {})
    w = sc.metrics_window
    shape = (f"{ref['frequency']:g} Hz {ref.get('shape', '')}, {ref['amplitude']:g} N above {ref['preload']:g} N"
             if {"frequency", "amplitude", "preload"} <= set(ref) else Path(study.base).stem)
    return (f"Sensitivity: each feature alone on the ideal USMPlant ({shape}); measured-force error over "
            f"{w[0]:g}-{w[1]:g} s of {sc.stop_time:g} s")


@dataclass
class SensitivityResult:
    out: Path
    cells: list
    summary: object


def run_sensitivity(controllers=None, study_file=None, workers=None, scheduler=None, out=None,
                    echo=print, stop_time=None, plots=True, flavour: str | None = "auto") -> SensitivityResult:
    """The study's runs for every controller into out (default results/sensitivity/): table.md,
    sensitivity.json, sensitivity.png, and the batch's runs/ (metrics only), batch.csv, batch.md."""
    from usmforce.controllers import LAWS
    study = load_study(study_file)
    ctrl = [controller_overlay(c) for c in (controllers or list(LAWS))]
    labels = [c[0] for c in ctrl]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"controllers with the same name: {labels}")
    sweep, rows = build(study, ctrl, stop_time, flavour)
    native = all(Path(r.scenario.system) == system_of("native") for r in sweep.runs)
    out = Path(out) if out else paths.results_dir("sensitivity")
    with results_lock(out, None, "usmforce sensitivity"):
        return _sensitivity_locked(sweep, rows, study, labels, native, out, workers, scheduler, echo, plots)


def _sensitivity_locked(sweep, rows, study, labels, native, out, workers, scheduler, echo,
                        plots) -> SensitivityResult:
    summary = run_sweep(sweep, out, workers, scheduler, echo, plots=False, metrics_only=True)
    found = cells(sweep, out)
    agg = aggregate(rows, found, study.orders)
    head = title(study, sweep)
    engine_note = "native FMUs" if native else "FMUs"
    atomic_write_text(out / "table.md", markdown(agg, labels, study.orders, head, engine_note))
    atomic_write_text(out / "sensitivity.json", json.dumps(
        {"study": str(study.path), "native": native, "seeds": list(study.seeds),
         "features": [{"id": f.id, "description": f.description, "parameters": list(f.parameters),
                       "scales": list(f.scales)} for f in study.features],
         "runs": found, "cells": agg}, indent=2) + "\n")
    if plots:
        figure(agg, labels, study.orders, out / "sensitivity.png", head)
    return SensitivityResult(out, agg, summary)
