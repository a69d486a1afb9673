"""Sweep files: a base scenario and axes -> the runs (ids, merged scenario tables), checked before anything runs."""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from contextlib import ExitStack, contextmanager
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from usmforce.errors import shown, unknown_keys
from usmforce.experiments.scenario import (base_path, with_flavour, COMPONENT_TABLES, KEYS, ScenarioError, absolutize, from_dict, load_raw,
                                           load_with_base, merge)

SWEEP_KEYS = {"base", "description", "axes"}
#: the most runs one sweep may have (the product of its axes, counted before any run is made: about 12 s and
#: 250 MB to check them all on the client); also the most values of one range or random axis
MAX_RUNS = 100_000

@dataclass
class Axis:
    key: str
    values: list           # what goes into the scenario table (overlay tables for an overlay axis)
    labels: list           # JSON-able value per entry: ids, tables and plots use it
    overlay: bool = False


@dataclass
class Run:
    id: str
    params: dict           # axis key -> label
    raw: dict              # merged scenario table (paths absolute)
    scenario: object       # usmforce.scenario.Scenario

    @property
    def variant(self) -> str:
        sc = self.scenario
        return sc.variant if sc.controller_fmu is None else Path(sc.controller_fmu).stem


@dataclass
class Sweep:
    path: Path
    name: str
    description: str
    axes: list
    runs: list = field(default_factory=list)
    inputs: dict | None = None   # run id -> {file: sha256}: usmforce.batch.results.input_files
    runs_folder: str = "runs"    # each run's folder in the results folder: <out>/<runs_folder>/<id> ("": <out>/<id>)

    def runs_dir(self, out) -> Path:
        """The folder that holds the runs' folders in the results folder `out`."""
        return Path(out) / self.runs_folder if self.runs_folder else Path(out)


def _where(path, key=None) -> str:
    return f"{path}: axis {shown(key)}" if key is not None else str(path)


def _num(path, key, name, value, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ScenarioError(f"{_where(path, key)}: {shown(name)} must be a finite number, got {shown(value)}")
    if integer and (float(value) != int(value) or value < 1):
        raise ScenarioError(f"{_where(path, key)}: {shown(name)} must be a whole number >= 1, got {shown(value)}")
    return int(value) if integer else float(value)


def _count(path, key, name, value) -> int:
    """The number of values of a range or random axis: a whole number from 1 to MAX_RUNS (refused before any
    value is made)."""
    n = _num(path, key, name, value, integer=True)
    if n > MAX_RUNS:
        raise ScenarioError(f"{_where(path, key)}: {name!r} = {n}: more than {MAX_RUNS} values (usmforce.batch.sweep."
                            f"MAX_RUNS); split the sweep")
    return n


def _check_table(path, key, table, allowed, required):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(f"{_where(path, key)}: {unknown_keys(unknown, allowed)}")
    missing = [k for k in required if k not in table]
    if missing:
        raise ScenarioError(f"{_where(path, key)}: missing {shown(missing[0])} (need {', '.join(required)})")


def _axis_values(path: Path, key: str, spec) -> list:
    """The list of values of one axis (lists as they are; ranges and random samples expanded)."""
    import numpy as np
    if isinstance(spec, list):
        if not spec:
            raise ScenarioError(f"{_where(path, key)}: empty list of values")
        return list(spec)
    if not isinstance(spec, dict):
        raise ScenarioError(f"{_where(path, key)}: expected a list of values, a range table {{start, stop, num}} "
                            f"or random samples {{random, low, high, n, seed}}; got {shown(spec)}")
    if "random" in spec:
        _check_table(path, key, spec, ("random", "low", "high", "n", "seed"), ("random", "low", "high", "n", "seed"))
        low, high = (_num(path, key, k, spec[k]) for k in ("low", "high"))
        n = _count(path, key, "n", spec["n"])
        if isinstance(spec["seed"], bool) or not isinstance(spec["seed"], int) or spec["seed"] < 0:
            raise ScenarioError(f"{_where(path, key)}: 'seed' must be a whole number >= 0, got {shown(spec['seed'])}")
        if not low < high:
            raise ScenarioError(f"{_where(path, key)}: need low < high, got low = {shown(low)}, high = {shown(high)}")
        rng = np.random.default_rng(spec["seed"])
        if spec["random"] == "uniform":
            return [float(v) for v in rng.uniform(low, high, n)]
        if spec["random"] == "loguniform":
            if not low > 0:
                raise ScenarioError(f"{_where(path, key)}: loguniform needs low > 0, got {shown(low)}")
            return [float(v) for v in np.exp(rng.uniform(math.log(low), math.log(high), n))]
        raise ScenarioError(f"{_where(path, key)}: 'random' = {shown(spec['random'])}; use 'uniform' or 'loguniform'")
    _check_table(path, key, spec, ("start", "stop", "num", "scale"), ("start", "stop", "num"))
    start, stop = (_num(path, key, k, spec[k]) for k in ("start", "stop"))
    num = _count(path, key, "num", spec["num"])
    scale = spec.get("scale", "linear")
    if scale == "linear":
        return [float(v) for v in np.linspace(start, stop, num)]
    if scale == "log":
        if not (start > 0 and stop > 0):
            raise ScenarioError(f"{_where(path, key)}: scale = 'log' needs start > 0 and stop > 0")
        return [float(v) for v in np.geomspace(start, stop, num)]
    raise ScenarioError(f"{_where(path, key)}: 'scale' = {shown(scale)}; use 'linear' or 'log'")


def _set_dotted(table: dict, key: str, value) -> None:
    head, _, tail = key.partition(".")
    if tail:
        table.setdefault(head, {})[tail] = value
    else:
        table[head] = value


def _check_key(path: Path, key: str) -> None:
    head, dot, tail = key.partition(".")
    tables = COMPONENT_TABLES + ("parameter_sets",)
    if head not in KEYS or head in ("base", "name"):
        raise ScenarioError(f"{_where(path, key)}: {shown(head)} is not a scenario key that can be swept; "
                            f"use one of {', '.join(sorted(KEYS - {'base', 'name'}))} (dotted for tables, "
                            f"e.g. 'plant.k_e'), or a list of overlay tables with an 'id'")
    if head in tables and (not tail or "." in tail):
        raise ScenarioError(f"{_where(path, key)}: {shown(head)} is a table: name one entry, e.g. '{head}.<name>'")
    if head not in tables and dot:
        raise ScenarioError(f"{_where(path, key)}: {shown(head)} is not a table; write it without a dot")


def _label(value):
    if isinstance(value, (list, tuple)):
        return [_label(v) for v in value]
    if isinstance(value, str) and value.endswith(".ssv"):
        return Path(value).stem
    return value


def _make_axis(path: Path, key: str, spec) -> Axis:
    if not isinstance(key, str) or not key:
        raise ScenarioError(f"{path}: axis names must be non-empty strings")
    values = _axis_values(path, key, spec)
    if all(isinstance(v, dict) for v in values):
        overlays, labels = [], []
        for i, table in enumerate(values):
            if not isinstance(table.get("id"), str) or not table["id"]:
                raise ScenarioError(f"{_where(path, key)}: overlay table [{i}] needs an 'id' string")
            body = {k: v for k, v in table.items() if k != "id"}
            bad = sorted(k for k in body if k not in KEYS or k in ("base", "name"))
            if bad:
                raise ScenarioError(f"{_where(path, key)}: overlay {shown(table['id'])}: {shown(bad[0])} is not a scenario key "
                                    f"that can be set here")
            absolutize(body, path)
            overlays.append(body)
            labels.append(table["id"])
        if len(set(labels)) != len(labels):
            raise ScenarioError(f"{_where(path, key)}: overlay ids must be unique, got {labels}")
        return Axis(key, overlays, labels, overlay=True)
    if any(isinstance(v, dict) for v in values):
        raise ScenarioError(f"{_where(path, key)}: mixes tables and plain values")
    _check_key(path, key)
    out = []
    for v in values:
        if key.startswith("parameter_sets."):
            v = [v] if isinstance(v, str) else v
            if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
                raise ScenarioError(f"{_where(path, key)}: each value must be a .ssv name or a list of them, got {shown(v)}")
        mini = {}
        _set_dotted(mini, key, v)
        absolutize(mini, path)
        head, _, tail = key.partition(".")
        out.append(mini[head][tail] if tail else mini[head])
    labels = [_label(v) for v in out]
    canon = [json.dumps(lab, sort_keys=True) for lab in labels]
    if len(set(canon)) != len(canon):
        raise ScenarioError(f"{_where(path, key)}: repeated value in {labels}")
    return Axis(key, out, labels)


def canonical(params: dict) -> str:
    return json.dumps(params, sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_id(params: dict) -> str:
    """Readable prefix of the axis values + sha256 of their canonical JSON (10 hex digits).

    The prefix lists text values (variant, overlay ids, parameter sets) first, then numbers as
    <last part of the key>=<value> (k_1=0.03, not k_10.03), each group sorted by key: independent of the axes'
    order."""
    digest = hashlib.sha256(canonical(params).encode()).hexdigest()[:10]
    texts, numbers = [], []
    for key in sorted(params):
        value = params[key]
        if isinstance(value, list):
            texts.append("+".join(map(str, value)))
        elif isinstance(value, str):
            texts.append(value)
        else:
            numbers.append(f"{key.rsplit('.', 1)[-1]}={value:g}" if isinstance(value, float) else
                           f"{key.rsplit('.', 1)[-1]}={value}")
    prefix = re.sub(r"[^A-Za-z0-9._+=-]+", "-", "_".join(texts + numbers)).strip("-_.")[:60]
    return f"{prefix}-{digest}" if prefix else digest


def load_sweep(path, flavour: str | None = None) -> Sweep:
    """The runs of a sweep file. flavour: "python" or "native" for every run, "auto" (native when built,
    unless the sweep sets its own system or flavour), None: as the files say."""
    path, raw = load_with_base(path, SWEEP_KEYS | {"engine"}, "sweeps")
    if "engine" in raw:   # (a key of earlier versions)
        raise ScenarioError(f"{path}: key 'engine': there is one engine now, the FMUs (the native ones when built, "
                            f"which run the pure cores' numbers bit for bit and faster): remove the key")
    axes_raw = raw.get("axes")
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise ScenarioError(f"{path}: key 'axes': needs a table with at least one axis (scenario key -> values)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{path}: key 'description': expected a string")
    base = load_raw(base_path(path, raw["base"]))
    base.pop("name", None)
    sweep = Sweep(path, path.stem, description, [_make_axis(path, k, v) for k, v in axes_raw.items()])
    count = math.prod(len(a.values) for a in sweep.axes)
    if count > MAX_RUNS:    # counted, not enumerated: refused at once, however many
        raise ScenarioError(f"{path}: {count} runs ({' x '.join(f'{len(a.values)} {shown(a.key)}' for a in sweep.axes)}), "
                            f"more than {MAX_RUNS} in one sweep (usmforce.batch.sweep.MAX_RUNS); split the sweep")
    seen = {}
    for combo in itertools.product(*(range(len(a.values)) for a in sweep.axes)):
        params = {a.key: a.labels[i] for a, i in zip(sweep.axes, combo)}
        rid = run_id(params)
        if rid in seen:  # pragma: no cover - sha256 prefix collision
            raise ScenarioError(f"{path}: runs {seen[rid]} and {params} get the same id {rid}")
        seen[rid] = params
        table = {}
        for a, i in zip(sweep.axes, combo):
            if a.overlay:
                table = merge(table, a.values[i])
            else:
                _set_dotted(table, a.key, a.values[i])
        where = f"{path}: run {rid} ({', '.join(f'{k} = {v!r}' for k, v in params.items())})"
        merged = with_flavour(merge(base, table), flavour, where)
        merged["name"] = rid
        sweep.runs.append(Run(rid, params, merged, from_dict(merged, where)))
    return sweep


def plan_key(sc) -> tuple:
    """What a run's resolution depends on besides its override values: runs of one key share one plan."""
    return (str(sc.system), sc.variant, str(sc.controller_fmu), json.dumps(sc.parameter_sets, sort_keys=True),
            json.dumps({c: sorted(v) for c, v in sc.overrides.items()}, sort_keys=True),
            json.dumps(sc.roles, sort_keys=True), json.dumps(sc.ports, sort_keys=True))


@contextmanager
def planned(sweep: Sweep, runs: list):
    """{run id: usmforce.experiments.run.RunPlan} of `runs`, each scenario resolved against its system once per
    plan_key and given its own override values (RunPlan.with_values): the check of every run before anything
    runs (a ScenarioError naming the run), the FMUs the bundle ships, what each worker runs. The plans' FMU paths
    are valid inside the `with` (an .ssp archive is extracted for as long)."""
    from usmforce.experiments.run import plan
    from usmforce.ssp.read import SspFolder
    from usmforce.ssp import SspError
    from usmforce.fmi.fmu import FmuError
    with ExitStack() as stack:
        folders, by_key, out = {}, {}, {}
        for run in runs:
            sc = run.scenario
            key = plan_key(sc)
            try:
                if key not in by_key:
                    if str(sc.system) not in folders:
                        folders[str(sc.system)] = stack.enter_context(SspFolder(sc.system))
                    by_key[key] = dataclasses.replace(plan(sc, folders[str(sc.system)], hashes=True), notes=[])
                    out[run.id] = by_key[key]   # (unit-slip notes are a single run's: a sweep varies values)
                else:
                    out[run.id] = by_key[key].with_values(sc)
            except (SspError, FmuError, ScenarioError) as exc:
                raise ScenarioError(f"{sweep.path}: run {run.id}: {exc}") from None
            if sweep.inputs is None:
                sweep.inputs = {}
            sweep.inputs.setdefault(run.id, out[run.id].inputs)   # what run.json records (results.input_files)
        yield out


def precheck(sweep: Sweep) -> None:
    """Every run of the sweep resolves: its FMUs are there, every parameter name it sets exists (planned)."""
    with planned(sweep, sweep.runs):
        pass
