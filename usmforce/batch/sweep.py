"""Scripted batches: sweeps over scenario keys, run in parallel, resumable.

A sweep file (TOML) names a base scenario and the axes to vary; the runs are the product of the
axes. Keys of a sweep file:

| key         | meaning                                                                           |
|-------------|-----------------------------------------------------------------------------------|
| base        | path of the base scenario (relative to the sweep file, like a scenario's `base`)  |
| description | free text                                                                         |
| engine      | "fmu" (default: the co-simulation of the FMUs) or "cores" (the in-process loop of |
|             | the pure cores, usmforce.cosim.cores: bit-identical, no FMUs, no plots)            |
| [axes]      | dotted scenario key -> values (see below); at least one axis                      |

An axis key is a scenario key in dotted form: "variant", "stop_time", "reference.frequency",
"plant.k_e", "controller.k_1", "parameter_sets.plant" (a value is one .ssv name, or a list of
them), ... Its values are one of
- a list: `"reference.frequency" = [0.25, 0.5, 1.0]`;
- a range: `"plant.k_e" = {start = 500.0, stop = 2000.0, num = 4}` (inclusive; `scale = "log"`
  for geometric spacing);
- random samples: `"plant.seed" = {random = "uniform", low = 1, high = 1000, n = 5, seed = 7}`
  (`"loguniform"` too; numpy's default_rng(seed), so the same file gives the same samples);
- a list of tables, each a scenario overlay with an `id` (the axis value in ids, tables and
  plots), for settings that go together: `setup = [{id = "PIDC_tuned", variant = "PIDC",
  parameter_sets = {controller = ["../tuned/nominal/PIDC.ssv"]}}, ...]`; the axis key is then a label.
Paths in axis values (.ssv files, system, controller_fmu) are relative to the sweep file.

Every run's scenario is the base merged with the run's axis values, checked by
usmforce.scenario.from_dict before anything runs. Its id is a readable prefix of the axis values
plus the first 10 hex digits of the sha256 of the canonical JSON of {axis: value}: the same
parameters always give the same id, in any order of the axes.

Results (`--out`, default results/batch/<sweep name>/):

    runs/<id>/          timeseries.csv, metrics.json (and force.png with the fmu engine), run.json
    runs/<id>.failed/   error.json (+ the rows computed before the failure), run.json
    batch.csv, batch.md every run of the sweep: its axis values, status, metrics or error
    sweep_<axis>.png    e_rms and e_max vs each swept axis, one line per controller

A run is done iff `runs/<id>/metrics.json` exists; running the same sweep again runs only the
runs that are not done (failed ones are retried). Every finished run is written by the client,
atomically (temporary folder, then rename), as soon as its result arrives, so an interrupted
batch (Ctrl-C, a killed worker, a killed client) loses only the runs in flight. `run.json`
records the run's inputs; a finished run whose inputs differ from the sweep's (the base
scenario was edited) is an error, not silently reused or overwritten.

Execution. Local (default): `concurrent.futures.ProcessPoolExecutor`, one worker process per
core (`--workers N`). Chosen over a dask LocalCluster for the default because it starts in
well under a second, needs no scheduler/nanny processes, and its workers die with the client;
dask.distributed (`--scheduler ADDRESS`) runs the same tasks on an existing cluster. The files
a batch needs (the SSD folder or .ssp with its FMUs, extra .ssv files, a replacement controller
FMU) are zipped once on the client into a bundle; local workers receive it once each (pool
initializer), dask workers through one broadcast `client.scatter`. Each worker process extracts
it once into a temporary folder and then runs its tasks one at a time: pythonfmu puts every
FMU's Python into the process's one interpreter, so a worker process creates and frees its own
FMU instances for each run (several threads per dask worker are serialised by a lock: start
workers with `--nthreads 1`). Workers write nothing where the client reads: results (files
included) travel back to the client, so the cluster needs no shared file system.
"""
from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import socket
import tempfile
import threading
import time
import traceback
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from usmforce import paths
from usmforce.experiments.scenario import (COMPONENT_TABLES, ScenarioError, KEYS, absolutize, merge, dropout_steps, from_dict,
                       load_raw, load_with_base)

SWEEP_KEYS = {"base", "description", "engine", "axes"}
ENGINES = ("fmu", "cores")
METRIC_COLUMNS = (("e_rms", "measured", "e_rms"), ("e_max", "measured", "e_max"), ("e_rms_true", "true", "e_rms"),
                  ("e_max_true", "true", "e_max"), ("u_rms", "effort", "u_rms"))
BUNDLE = "@bundle/"


class BatchError(RuntimeError):
    """A batch cannot go on (inconsistent results folder, cluster unreachable, ...)."""


# == sweep files ===================================================================================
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
    engine: str
    axes: list
    runs: list = field(default_factory=list)


def _where(path, key=None) -> str:
    return f"{path}: axis {key!r}" if key is not None else str(path)


def _num(path, key, name, value, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ScenarioError(f"{_where(path, key)}: {name!r} must be a finite number, got {value!r}")
    if integer and (float(value) != int(value) or value < 1):
        raise ScenarioError(f"{_where(path, key)}: {name!r} must be a whole number >= 1, got {value!r}")
    return int(value) if integer else float(value)


def _check_table(path, key, table, allowed, required):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ScenarioError(f"{_where(path, key)}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}")
    missing = [k for k in required if k not in table]
    if missing:
        raise ScenarioError(f"{_where(path, key)}: missing {missing[0]!r} (need {', '.join(required)})")


def _axis_values(path: Path, key: str, spec) -> list:
    """The list of values of one axis (lists as they are; ranges and random samples expanded)."""
    import numpy as np
    if isinstance(spec, list):
        if not spec:
            raise ScenarioError(f"{_where(path, key)}: empty list of values")
        return list(spec)
    if not isinstance(spec, dict):
        raise ScenarioError(f"{_where(path, key)}: expected a list of values, a range table {{start, stop, num}} "
                            f"or random samples {{random, low, high, n, seed}}; got {spec!r}")
    if "random" in spec:
        _check_table(path, key, spec, ("random", "low", "high", "n", "seed"), ("random", "low", "high", "n", "seed"))
        low, high = (_num(path, key, k, spec[k]) for k in ("low", "high"))
        n = _num(path, key, "n", spec["n"], integer=True)
        if isinstance(spec["seed"], bool) or not isinstance(spec["seed"], int) or spec["seed"] < 0:
            raise ScenarioError(f"{_where(path, key)}: 'seed' must be a whole number >= 0, got {spec['seed']!r}")
        if not low < high:
            raise ScenarioError(f"{_where(path, key)}: need low < high, got low = {low!r}, high = {high!r}")
        rng = np.random.default_rng(spec["seed"])
        if spec["random"] == "uniform":
            return [float(v) for v in rng.uniform(low, high, n)]
        if spec["random"] == "loguniform":
            if not low > 0:
                raise ScenarioError(f"{_where(path, key)}: loguniform needs low > 0, got {low!r}")
            return [float(v) for v in np.exp(rng.uniform(math.log(low), math.log(high), n))]
        raise ScenarioError(f"{_where(path, key)}: 'random' = {spec['random']!r}; use 'uniform' or 'loguniform'")
    _check_table(path, key, spec, ("start", "stop", "num", "scale"), ("start", "stop", "num"))
    start, stop = (_num(path, key, k, spec[k]) for k in ("start", "stop"))
    num = _num(path, key, "num", spec["num"], integer=True)
    scale = spec.get("scale", "linear")
    if scale == "linear":
        return [float(v) for v in np.linspace(start, stop, num)]
    if scale == "log":
        if not (start > 0 and stop > 0):
            raise ScenarioError(f"{_where(path, key)}: scale = 'log' needs start > 0 and stop > 0")
        return [float(v) for v in np.geomspace(start, stop, num)]
    raise ScenarioError(f"{_where(path, key)}: 'scale' = {scale!r}; use 'linear' or 'log'")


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
        raise ScenarioError(f"{_where(path, key)}: {head!r} is not a scenario key that can be swept; "
                            f"use one of {', '.join(sorted(KEYS - {'base', 'name'}))} (dotted for tables, "
                            f"e.g. 'plant.k_e'), or a list of overlay tables with an 'id'")
    if head in tables and (not tail or "." in tail):
        raise ScenarioError(f"{_where(path, key)}: {head!r} is a table: name one entry, e.g. '{head}.<name>'")
    if head not in tables and dot:
        raise ScenarioError(f"{_where(path, key)}: {head!r} is not a table; write it without a dot")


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
                raise ScenarioError(f"{_where(path, key)}: overlay {table['id']!r}: {bad[0]!r} is not a scenario key "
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
                raise ScenarioError(f"{_where(path, key)}: each value must be a .ssv name or a list of them, got {v!r}")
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
    <last part of the key><value>, each group sorted by key: independent of the axes' order."""
    digest = hashlib.sha256(canonical(params).encode()).hexdigest()[:10]
    texts, numbers = [], []
    for key in sorted(params):
        value = params[key]
        if isinstance(value, list):
            texts.append("+".join(map(str, value)))
        elif isinstance(value, str):
            texts.append(value)
        else:
            numbers.append(f"{key.rsplit('.', 1)[-1]}{value:g}" if isinstance(value, float) else
                           f"{key.rsplit('.', 1)[-1]}{value}")
    prefix = re.sub(r"[^A-Za-z0-9._+=-]+", "-", "_".join(texts + numbers)).strip("-_.")[:60]
    return f"{prefix}-{digest}" if prefix else digest


def load_sweep(path) -> Sweep:
    path, raw = load_with_base(path, SWEEP_KEYS)
    engine = raw.get("engine", "fmu")
    if engine not in ENGINES:
        raise ScenarioError(f"{path}: key 'engine': {engine!r}; use {' or '.join(map(repr, ENGINES))}")
    axes_raw = raw.get("axes")
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise ScenarioError(f"{path}: key 'axes': needs a table with at least one axis (scenario key -> values)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{path}: key 'description': expected a string")
    base = load_raw(path.parent / raw["base"])
    base.pop("name", None)
    sweep = Sweep(path, path.stem, description, engine, [_make_axis(path, k, v) for k, v in axes_raw.items()])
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
        merged = merge(base, table)
        merged["name"] = rid
        where = f"{path}: run {rid} ({', '.join(f'{k} = {v!r}' for k, v in params.items())})"
        sweep.runs.append(Run(rid, params, merged, from_dict(merged, where)))
    return sweep


def precheck(sweep: Sweep) -> None:
    """Every parameter name a run sets exists in its FMUs (once per distinct combination)."""
    from usmforce.experiments.run import _overrides
    from usmforce.ssp.read import SspFolder
    from usmforce.ssp import SspError
    from usmforce.cosim.system import component_specs
    from usmforce.fmi.fmu import FmuError
    seen = set()
    for run in sweep.runs:
        sc = run.scenario
        key = (str(sc.system), sc.variant, str(sc.controller_fmu),
               json.dumps({c: sorted(v) for c, v in sc.overrides.items()}, sort_keys=True),
               json.dumps(sc.parameter_sets, sort_keys=True))
        if key in seen:
            continue
        seen.add(key)
        try:
            with SspFolder(sc.system) as folder:
                desc = folder.ssd(sc.variant if sc.controller_fmu is None else None)
                component_specs(desc, _overrides(sc, folder), controller_fmu=sc.controller_fmu,
                                keep_bindings=sc.controller_fmu is None)  # as run.simulate_scenario
        except (SspError, FmuError, ScenarioError) as exc:
            raise ScenarioError(f"{sweep.path}: run {run.id}: {exc}") from None


# == bundle: the files the workers need, shipped once per worker ===================================
def make_bundle(runs: list) -> tuple:
    """(digest, zip bytes, {run id: scenario table with paths inside the bundle})."""
    buf = io.BytesIO()
    names = {}   # absolute path -> bundle path
    tables = {}
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        def add_file(p: Path, arc: str) -> None:
            info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, p.read_bytes())

        def system(p: str) -> str:
            if p not in names:
                arc = f"sys{len(names)}"
                src = Path(p)
                if src.is_dir():
                    for f in sorted(src.glob("*.ssd")):
                        add_file(f, f"{arc}/{f.name}")
                    for f in sorted((src / "resources").glob("*")):
                        if f.suffix in (".fmu", ".ssv"):
                            add_file(f, f"{arc}/resources/{f.name}")
                elif src.is_file():
                    with zipfile.ZipFile(src) as ssp:
                        for info in ssp.infolist():
                            if not info.is_dir():
                                zf.writestr(zipfile.ZipInfo(f"{arc}/{info.filename}", date_time=(1980, 1, 1, 0, 0, 0)),
                                            ssp.read(info))
                # a missing system stays missing: the run fails with the SSP reader's message
                names[p] = arc
            return BUNDLE + names[p]

        def single(p: str) -> str:
            if p not in names:
                arc = f"files/{len(names)}_{Path(p).name}"
                if Path(p).is_file():
                    add_file(Path(p), arc)
                names[p] = arc
            return BUNDLE + names[p]

        for run in runs:
            t = json.loads(json.dumps(run.raw))
            t["system"] = system(str(t.get("system", paths.ssp_dir())))
            if isinstance(t.get("controller_fmu"), str):
                t["controller_fmu"] = single(t["controller_fmu"])
            for comp, sets in (t.get("parameter_sets") or {}).items():
                t["parameter_sets"][comp] = [single(s) if s.endswith(".ssv") else s for s in sets]
            tables[run.id] = t
    data = buf.getvalue()
    return hashlib.sha256(data).hexdigest(), data, tables


_WORKER = {"bundles": {}, "lock": threading.Lock()}


def _bundle_root(payload) -> Path | None:
    if payload is None:
        return None
    digest, data = payload
    root = _WORKER["bundles"].get(digest)
    if root is None:
        import atexit
        from multiprocessing import util
        root = Path(tempfile.mkdtemp(prefix="usmforce_batch_"))
        from usmforce.fmi.fmu import extract_zip  # the same rules as every archive: no entry may leave the folder
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            extract_zip(zf, root, "FMU bundle")
        atexit.register(shutil.rmtree, root, True)   # a dask worker process
        # a multiprocessing worker ends with os._exit, skipping atexit: its exit runs these instead
        util.Finalize(None, shutil.rmtree, args=(root, True), exitpriority=10)
        _WORKER["bundles"][digest] = root
    return root


def _localize(value, root: Path):
    if isinstance(value, str) and value.startswith(BUNDLE):
        return str(root / value[len(BUNDLE):])
    if isinstance(value, list):
        return [_localize(v, root) for v in value]
    if isinstance(value, dict):
        return {k: _localize(v, root) for k, v in value.items()}
    return value


PARENT_POLL_S = 0.5   # how often a local worker checks that its client is alive


def _watch_parent(parent: int) -> None:
    """A local worker's guard: when its client dies (even by SIGKILL, which runs no clean-up in the
    client) the worker is re-parented; it then removes its bundle folders and exits at once."""
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            for root in list(_WORKER["bundles"].values()):
                shutil.rmtree(root, ignore_errors=True)
            os._exit(1)


def _worker_init(payload) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's: it stops the workers
    threading.Thread(target=_watch_parent, args=(os.getppid(),), name="usmforce-parent-watch", daemon=True).start()
    _WORKER["payload"] = payload
    _bundle_root(payload)


def _local_call(fn, *args):
    with _WORKER["lock"]:
        return fn(_WORKER.get("payload"), *args)


def _dask_call(fn, payload, *args):
    with _WORKER["lock"]:
        return fn(payload, *args)


def _stamp() -> dict:
    return {"host": socket.gethostname(), "pid": os.getpid(), "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "time_ns": time.time_ns()}


# == tasks (run in the workers) ====================================================================
def task_fmu(payload, rid: str, table: dict) -> dict:
    """One run through the FMU co-simulation (usmforce.run.run_scenario) in a private folder."""
    from usmforce.experiments.run import RunError, run_scenario
    root = _bundle_root(payload)
    tmp = Path(tempfile.mkdtemp(prefix="usmforce_run_"))
    try:
        t0 = time.perf_counter()
        try:
            sc = from_dict(_localize(table, root), f"run {rid}", name=rid)
            sc.name = rid
            o = run_scenario(sc, tmp)
            ok, error, folder, metrics = True, None, o.folder, o.metrics
        except RunError as exc:
            ok, error, folder, metrics = False, str(exc), tmp / f"{rid}.failed", None
        except Exception as exc:  # anything else is recorded as this run's failure, not the batch's
            ok, error, folder, metrics = False, f"{type(exc).__name__}: {exc}", None, None
            tb = traceback.format_exc()
        files = {}
        if folder is not None and folder.is_dir():
            files = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name != "error.json"}
        out = {"ok": ok, "metrics": metrics, "error": error, "files": files, "wall_s": time.perf_counter() - t0,
               "computed": _stamp()}
        if not ok and folder is None:
            out["traceback"] = tb
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def core_spec(sc) -> dict:
    """The in-process loop's inputs for a scenario: parameter values as the FMU path would set them."""
    from usmforce.experiments.run import _overrides
    from usmforce.ssp.read import SspFolder
    if sc.controller_fmu is not None:
        raise ScenarioError(f"{sc.path}: the 'cores' engine runs the registered laws only, not controller_fmu")
    with SspFolder(sc.system) as folder:
        desc = folder.ssd(sc.variant)
        over = _overrides(sc, folder)
        params = {c: {**desc.components[c].parameters, **over.get(c, {})} for c in ("plant", "controller", "reference")}
    return {"variant": sc.variant, "plant": params["plant"], "law": params["controller"],
            "reference": params["reference"], "stop": sc.stop_time, "step": sc.step_size, "mode": sc.mode,
            "command_delay": sc.command_delay, "zero_start": sc.zero_start,
            "dropout_steps": dropout_steps(sc),
            "window": list(sc.metrics_window), "settle_band": sc.settle_band}


def simulate_spec(spec: dict, law_overrides: dict | None = None):
    """(Result, metrics) of a core spec on the in-process loop; raises on failure."""
    from usmforce.experiments import metrics as metrics_mod
    from usmforce.cosim.cores import simulate_cores
    from usmforce.cosim.master import Result
    law = dict(spec["law"], **(law_overrides or {}))
    names, data = simulate_cores(spec["variant"], spec["plant"], law, spec["reference"], spec["stop"], spec["step"],
                                 mode=spec["mode"], command_delay=spec.get("command_delay", 0),
                                 zero_start=spec.get("zero_start", False), dropout_steps=spec.get("dropout_steps", ()))
    import importlib
    from usmforce.controllers import LAWS
    from usmforce.experiments.metrics import U_LIMIT
    resolved = importlib.import_module(LAWS[spec["variant"]].__module__).validate(law)
    result = Result(list(names), data, {"u_limit": resolved.get("u_max", U_LIMIT)})
    return result, metrics_mod.compute(result, spec["window"], spec["settle_band"])


def cores_provenance(sc, spec: dict) -> dict:
    """provenance.json and columns.json of a cores-engine run (as usmforce.experiments.provenance writes for an
    FMU run): the resolved parameters of each core and the sha256 of the model sources instead of
    FMU hashes."""
    import importlib
    from usmforce.controllers import LAWS
    from usmforce.plant import reference, stage
    from usmforce.experiments import provenance
    from usmforce.runtime.interface import check_values
    law = importlib.import_module(LAWS[spec["variant"]].__module__)
    tables = {"plant": (stage, stage.validate(spec["plant"])), "controller": (law, law.validate(spec["law"])),
              "reference": (reference, check_values(reference.PARAMETERS, spec["reference"]))}
    comps = {}
    for name, (module, params) in tables.items():
        src = Path(module.__file__)
        comps[name] = {"core": f"{module.__name__} ({src.name})", "sha256": provenance.sha256(src),
                       "parameters": params, "units": {v.name: v.unit for v in module.VARIABLES if v.unit}}
    meta = {"components": comps, "delays": {"plant.u": spec.get("command_delay", 0)} if spec.get("command_delay")
            else {}}
    from usmforce.cosim.cores import COLUMNS
    doc = provenance.record(sc, meta, engine="cores")
    return {"provenance.json": (json.dumps(doc, indent=2, default=str) + "\n").encode(),
            "columns.json": (json.dumps(provenance.column_units(COLUMNS, meta), indent=2) + "\n").encode()}


def task_cores(payload, rid: str, spec: dict) -> dict:
    from usmforce.experiments.run import write_csv
    t0 = time.perf_counter()
    try:
        result, m = simulate_spec(spec)
    except Exception as exc:
        return {"ok": False, "metrics": None, "error": f"{type(exc).__name__}: {exc}", "files": {},
                "wall_s": time.perf_counter() - t0, "computed": _stamp()}
    wall = time.perf_counter() - t0
    m.update({"scenario": rid, "variant": spec["variant"], "stop_time": spec["stop"], "step_size": spec["step"],
              "mode": spec["mode"], "engine": "cores", "wall_time_s": wall,
              "real_time_factor": spec["stop"] / wall if wall > 0 else None})
    buf = io.StringIO()
    write_csv(buf, result.names, result.data)
    return {"ok": True, "metrics": m, "error": None, "wall_s": wall, "computed": _stamp(),
            "files": {"timeseries.csv": buf.getvalue().encode(), "metrics.json": (json.dumps(m, indent=2) + "\n").encode()}}


# == executors =====================================================================================
class LocalExecutor:
    """Worker processes on this machine (ProcessPoolExecutor, spawn), one task per worker at a time.

    A worker that dies (killed, crashed in an FMU) breaks the pool: the pool is restarted and the
    runs that were in flight are resubmitted; a run in flight during two such deaths is failed.
    """

    def __init__(self, workers: int | None = None, payload=None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.payload = payload
        self.description = f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"
        self._pool = None

    def _start(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_worker_init, initargs=(self.payload,))

    def imap(self, fn, items):
        """Yield (key, result, error) as tasks finish; items: [(key, args)]."""
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        if self._pool is None:
            self._start()
        pending, inflight, deaths = deque(items), {}, {}
        while pending or inflight:
            while pending and len(inflight) < self.workers:
                key, args = pending.popleft()
                inflight[self._pool.submit(_local_call, fn, *args)] = (key, args)
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                key, args = inflight.pop(fut)
                try:
                    yield key, fut.result(), None
                except BrokenProcessPool:
                    broken = True
                    inflight[fut] = (key, args)
                except Exception as exc:
                    yield key, None, f"{type(exc).__name__}: {exc}"
            if broken:
                lost = list(inflight.values())
                inflight.clear()
                self._kill()
                self._start()
                for key, args in reversed(lost):
                    deaths[key] = deaths.get(key, 0) + 1
                    if deaths[key] >= 2:
                        yield key, None, "a worker process died twice while this run was in flight (crash in the run?)"
                    else:
                        pending.appendleft((key, args))

    def _kill(self):
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # our own worker processes, by object
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5)

    def close(self):
        """Let idle workers exit normally (they remove their bundle folder), then stop the rest."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(10)
            if p.is_alive():
                p.terminate()
                p.join(5)


class DaskExecutor:
    """The same tasks on an existing dask.distributed cluster (scheduler address or a Client)."""

    def __init__(self, scheduler, payload=None):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover
            raise BatchError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
        self._own = not hasattr(scheduler, "submit")
        try:
            self.client = Client(scheduler, timeout="10s") if self._own else scheduler
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"cannot reach the dask scheduler at {scheduler!r}: {exc}") from None
        self.description = f"dask cluster at {self.client.scheduler.address}"
        info = self.client.scheduler_info()
        nthreads = [w.get("nthreads", 1) for w in info.get("workers", {}).values()]
        self.workers = len(nthreads)
        if any(n > 1 for n in nthreads):
            self.description += " (workers with several threads run one task at a time: start them with --nthreads 1)"
        self._payload = self.client.scatter(payload, broadcast=True) if payload is not None else None
        self._futures = []

    def imap(self, fn, items):
        from distributed import as_completed
        futures = {}
        for key, args in items:
            fut = self.client.submit(_dask_call, fn, self._payload, *args, pure=False, key=f"usmforce-{key}-{time.time_ns()}")
            futures[fut] = key
        self._futures = list(futures)
        for fut in as_completed(list(futures)):
            key = futures[fut]
            try:
                yield key, fut.result(), None
            except Exception as exc:  # KilledWorker, lost connection, ...: this run failed
                yield key, None, f"{type(exc).__name__}: {exc}"
            fut.release()

    def close(self):
        try:
            if self._futures:
                self.client.cancel(self._futures)
        finally:
            if self._own:
                self.client.close()


def executor(workers=None, scheduler=None, payload=None):
    return DaskExecutor(scheduler, payload) if scheduler else LocalExecutor(workers, payload)


# == results folder ================================================================================
def _write_folder(runs_dir: Path, name: str, files: dict) -> Path:
    from usmforce.experiments.run import _replace
    tmp = runs_dir / f".{name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for fname, data in files.items():
        (tmp / Path(fname).name).write_bytes(data)
    final = runs_dir / name
    _replace(tmp, final)
    return final


def _diff(old, new, prefix=""):
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new)):
            d = _diff(old.get(k), new.get(k), f"{prefix}.{k}" if prefix else k)
            if d:
                return d
        return None
    return None if old == new else f"{prefix}: {old!r} then, {new!r} now"


def _inputs(run: Run, engine: str) -> dict:
    return {"id": run.id, "axes": run.params, "engine": engine, "scenario": json.loads(json.dumps(run.raw))}


def changed_inputs(run: Run, engine: str, out: Path) -> str | None:
    """The first difference between a finished run's recorded inputs (its run.json) and the run's
    inputs now, or None (same inputs, or nothing recorded)."""
    info = Path(out) / "runs" / run.id / "run.json"
    if not info.is_file():
        return None
    old = json.loads(info.read_text())
    old_in = {k: old.get(k) for k in ("axes", "scenario")}
    new_in = {k: v for k, v in _inputs(run, engine).items() if k in ("axes", "scenario")}
    return _diff(old_in, new_in)


def status(sweep: Sweep, out: Path) -> dict:
    """run id -> "done" | "failed" | "missing" (a run is done iff runs/<id>/metrics.json exists)."""
    runs_dir = Path(out) / "runs"
    st = {}
    for run in sweep.runs:
        if (runs_dir / run.id / "metrics.json").is_file():
            st[run.id] = "done"
            d = changed_inputs(run, sweep.engine, out)
            if d:
                raise BatchError(f"{runs_dir / run.id}: this finished run was computed from other inputs "
                                 f"({d}); use another --out, or delete the folder to recompute it")
        elif (runs_dir / f"{run.id}.failed" / "error.json").is_file():
            st[run.id] = "failed"
        else:
            st[run.id] = "missing"
    return st


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "+".join(map(str, v))
    return str(v)


def table_rows(sweep: Sweep, out: Path) -> list:
    runs_dir = Path(out) / "runs"
    rows = []
    for run in sweep.runs:
        row = {"id": run.id, "variant": run.variant, **{a.key: run.params[a.key] for a in sweep.axes}}
        mpath, epath = runs_dir / run.id / "metrics.json", runs_dir / f"{run.id}.failed" / "error.json"
        if mpath.is_file():
            m = json.loads(mpath.read_text())
            row["status"] = "done"
            for col, sec, key in METRIC_COLUMNS:
                row[col] = m.get(sec, {}).get(key)
            row["wall_s"] = m.get("wall_time_s")
            row["error"] = ""
        elif epath.is_file():
            row["status"] = "failed"
            row["error"] = json.loads(epath.read_text()).get("error", "")
        else:
            row["status"] = "missing"
            row["error"] = ""
        rows.append(row)
    return rows


def write_tables(sweep: Sweep, out: Path) -> list:
    rows = table_rows(sweep, out)
    cols = ["id", "status", "variant"] + [a.key for a in sweep.axes if a.key != "variant"] + \
        [c for c, _, _ in METRIC_COLUMNS] + ["wall_s", "error"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_fmt(r.get(c)) if not isinstance(r.get(c), float) else repr(r[c]) for c in cols])
    _atomic_text(Path(out) / "batch.csv", buf.getvalue())
    units = {"e_rms": " [N]", "e_max": " [N]", "e_rms_true": " [N]", "e_max_true": " [N]", "u_rms": " [V]",
             "wall_s": " [s]"}
    n_done = sum(r["status"] == "done" for r in rows)
    n_failed = sum(r["status"] == "failed" for r in rows)
    md = [f"# Batch {sweep.name}", "", sweep.description, "",
          f"Sweep file: `{sweep.path}`; engine: {sweep.engine}; {len(rows)} runs: {n_done} done, {n_failed} failed, "
          f"{len(rows) - n_done - n_failed} missing.", "",
          "| " + " | ".join(c + units.get(c, "") for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        md.append("| " + " | ".join(_fmt(r.get(c)).replace("|", "/").replace("\n", " ") for c in cols) + " |")
    _atomic_text(Path(out) / "batch.md", "\n".join(md) + "\n")
    return rows


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


# == the batch =====================================================================================
@dataclass
class BatchSummary:
    out: Path
    total: int
    skipped: int      # already done before this invocation
    ran: int          # computed now
    done: int         # done after this invocation
    failed: int
    missing: int
    wall: float


class Progress:
    def __init__(self, total_to_run: int, already: int, echo):
        self.n, self.already, self.echo = total_to_run, already, echo
        self.done = self.failed = 0
        self.t0 = time.perf_counter()

    def line(self, rid: str, res: dict | None, error: str | None) -> None:
        if error is None:
            self.done += 1
            from usmforce.experiments.run import _mn
            m = res["metrics"]["measured"]
            what = f"e_rms {_mn(m['e_rms'])} mN  e_max {_mn(m['e_max'])} mN  ({res['wall_s']:.1f} s)"
        else:
            self.failed += 1
            what = "FAILED: " + " ".join(str(error).split())[:160]
        k = self.done + self.failed
        el = time.perf_counter() - self.t0
        rate = k / el if el > 0 else 0.0
        remaining = self.n - k
        eta = remaining / rate if rate > 0 else float("nan")
        self.echo(f"[{k}/{self.n}] {rid:<40} {what} | done {self.done + self.already}, failed {self.failed}, "
                  f"remaining {remaining}, {rate:.2f} runs/s, ETA {eta:.0f} s")


def dry_run(sweep_path, out=None, engine=None) -> str:
    """What `usmforce batch --dry-run` prints: every run's id, status in `out` and axis values; runs nothing."""
    sweep = load_sweep(sweep_path)
    if engine:
        if engine not in ENGINES:
            raise ScenarioError(f"engine {engine!r}: use {' or '.join(ENGINES)}")
        sweep.engine = engine
    out = Path(out) if out else paths.results_dir("batch", sweep.name)
    st = status(sweep, out) if (out / "runs").is_dir() else {r.id: "missing" for r in sweep.runs}
    keys = [a.key for a in sweep.axes]
    lines = [f"batch {sweep.name} (dry run, nothing is run): {len(sweep.runs)} runs "
             f"({' x '.join(f'{len(a.labels)} {a.key}' for a in sweep.axes)}), engine {sweep.engine}, "
             f"results in {out}",
             f"  {sum(v == 'done' for v in st.values())} done, {sum(v == 'failed' for v in st.values())} failed, "
             f"{sum(v == 'missing' for v in st.values())} missing: a run would compute the failed and missing ones",
             "", "\t".join(["id", "status", *keys])]
    for run in sweep.runs:
        lines.append("\t".join([run.id, st[run.id], *(_fmt(run.params[k]) if not isinstance(run.params[k], float)
                                                      else repr(run.params[k]) for k in keys)]))
    return "\n".join(lines)


def run_batch(sweep_path, out=None, workers=None, scheduler=None, engine=None, echo=print, plots=True) -> BatchSummary:
    sweep = load_sweep(sweep_path)
    if engine:
        if engine not in ENGINES:
            raise ScenarioError(f"engine {engine!r}: use {' or '.join(ENGINES)}")
        sweep.engine = engine
    return run_sweep(sweep, Path(out) if out else paths.results_dir("batch", sweep.name), workers, scheduler, echo, plots)


def run_sweep(sweep: Sweep, out: Path, workers=None, scheduler=None, echo=print, plots=True) -> BatchSummary:
    """Run the sweep's runs that are not done into `out` (see the module docstring)."""
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    for stale in runs_dir.glob(".*.partial"):
        shutil.rmtree(stale, ignore_errors=True)
    for stale in runs_dir.glob(".*.old"):
        shutil.rmtree(stale, ignore_errors=True)
    st = status(sweep, out)
    todo = [r for r in sweep.runs if st[r.id] != "done"]
    skipped = len(sweep.runs) - len(todo)
    t0 = time.perf_counter()
    echo(f"batch {sweep.name}: {len(sweep.runs)} runs, {skipped} already done, {len(todo)} to run "
         f"(engine {sweep.engine}); results in {out}")
    if todo:
        if sweep.engine == "fmu":
            precheck(sweep)
            digest, data, tables = make_bundle(todo)
            payload, fn = (digest, data), task_fmu
            items = [(r.id, (r.id, tables[r.id])) for r in todo]
        else:
            payload, fn = None, task_cores
            specs_by_id = {r.id: core_spec(r.scenario) for r in todo}
            items = [(r.id, (r.id, specs_by_id[r.id])) for r in todo]
        by_id = {r.id: r for r in todo}
        ex = executor(workers, scheduler, payload)
        echo(f"  on {ex.description}")
        prog = Progress(len(todo), skipped, echo)
        last_table = 0.0
        try:
            for rid, res, err in ex.imap(fn, items):
                run = by_id[rid]
                info = {**_inputs(run, sweep.engine)}
                if err is None and not res["ok"]:
                    err = res["error"]
                if res is not None:
                    info["computed"] = res["computed"]
                files = dict(res["files"]) if res is not None else {}
                if err is None:
                    files["run.json"] = (json.dumps(info, indent=2) + "\n").encode()
                    if sweep.engine == "cores":
                        files.update(cores_provenance(run.scenario, specs_by_id[rid]))
                    _write_folder(runs_dir, rid, files)
                    shutil.rmtree(runs_dir / f"{rid}.failed", ignore_errors=True)
                else:
                    info["error"] = err
                    files["run.json"] = (json.dumps(info, indent=2) + "\n").encode()
                    err_doc = {"id": rid, "axes": run.params, "error": err}
                    if res is not None and res.get("traceback"):
                        err_doc["traceback"] = res["traceback"]
                    files["error.json"] = (json.dumps(err_doc, indent=2) + "\n").encode()
                    _write_folder(runs_dir, f"{rid}.failed", files)
                prog.line(rid, res, err)
                if time.perf_counter() - last_table > 2.0:
                    write_tables(sweep, out)
                    last_table = time.perf_counter()
        finally:
            ex.close()
            write_tables(sweep, out)
    rows = write_tables(sweep, out)
    if plots:
        from usmforce.reports.sweep_plots import sweep_plots
        for p in sweep_plots(sweep, rows, out):
            echo(f"  plot {p}")
    n_done = sum(r["status"] == "done" for r in rows)
    n_failed = sum(r["status"] == "failed" for r in rows)
    summary = BatchSummary(out, len(rows), skipped, len(todo), n_done, n_failed, len(rows) - n_done - n_failed,
                           time.perf_counter() - t0)
    echo(f"batch {sweep.name}: {n_done} of {len(rows)} runs done, {n_failed} failed; table {out / 'batch.md'}")
    return summary
