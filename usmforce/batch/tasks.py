"""One run in a worker: through the FMU co-simulation (`task_fmu`) or the in-process loop of the
cores (`task_cores`); each returns its result (metrics, files as bytes, where and when it ran) to
the client, which writes it."""
from __future__ import annotations

import io
import json
import os
import shutil
import socket
import tempfile
import time
import traceback
from pathlib import Path

from usmforce.batch.bundle import bundle_root, localize
from usmforce.experiments.scenario import ScenarioError, dropout_steps, from_dict
from usmforce.files import write_csv

def stamp() -> dict:
    """Where and when a result was computed."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "time_ns": time.time_ns()}


def task_fmu(payload, rid: str, table: dict, metrics_only: bool = False) -> dict:
    """One run through the FMU co-simulation (usmforce.run.run_scenario) in a private folder."""
    from usmforce.experiments.run import RunError, run_scenario
    root = bundle_root(payload)
    tmp = Path(tempfile.mkdtemp(prefix="usmforce_run_"))
    try:
        t0 = time.perf_counter()
        try:
            sc = from_dict(localize(table, root), f"run {rid}", name=rid)
            sc.name = rid
            o = run_scenario(sc, tmp, metrics_only=metrics_only, figure=False)   # the batch's figures: once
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
               "computed": stamp()}
        if not ok and folder is None:
            out["traceback"] = tb
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def core_spec(sc) -> dict:
    """The in-process loop's inputs for a scenario: parameter values as the FMU path would set them (loop_spec);
    ScenarioError for a controller_fmu, which the cores engine cannot run."""
    if sc.controller_fmu is not None:
        raise ScenarioError(f"{sc.path}: the 'cores' engine runs the registered laws only, not controller_fmu")
    return loop_spec(sc)


def loop_spec(sc) -> dict:
    """A scenario's closed loop as simulate_spec (the cores) and simulate_spec_fmus (the native FMUs) take it:
    parameter values as the FMU path would set them, the timing and the interventions. For a controller FMU from
    elsewhere (`controller_fmu`, `ports`; the native FMUs' loop only) "law" holds the controller's values from the
    scenario's parameter sets and overrides (the FMU's own defaults otherwise), "variant" is None."""
    from usmforce.experiments.run import parameter_overrides
    from usmforce.ssp.read import SspFolder
    fmu = sc.controller_fmu is not None
    with SspFolder(sc.system) as folder:
        desc = folder.ssd(None if fmu else sc.variant)
        roles = desc.roles(sc.roles)
        over = parameter_overrides(sc, folder)
        params = {c: {**desc.components[roles[c]].parameters, **over.get(c, {})} for c in ("plant", "controller", "reference")}
    spec = {"variant": sc.variant, "plant": params["plant"], "law": params["controller"],
            "reference": params["reference"], "stop": sc.stop_time, "step": sc.step_size, "mode": sc.mode,
            "command_delay": sc.command_delay, "zero_start": sc.zero_start,
            "dropout_steps": dropout_steps(sc),
            "window": list(sc.metrics_window), "settle_band": sc.settle_band}
    if fmu:
        spec.update(variant=None, controller_fmu=str(sc.controller_fmu), ports=dict(sc.ports),
                    law=dict(over.get("controller", {})))
    return spec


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


def simulate_spec_fmus(spec: dict, law_overrides: dict | None = None, system=None):
    """(Result, metrics) of a core spec through the FMUs of `system` (default ./ssp/native) in the
    project's master: the same parameter values, timing options and rows as `simulate_spec` (the
    FMUs equal the cores bit for bit: tests/system/test_master.py, tests/native); raises on failure."""
    from usmforce.cosim.master import simulate
    from usmforce.cosim.system import component_specs
    from usmforce.experiments import metrics as metrics_mod
    from usmforce.experiments.run import u_limit
    from usmforce.experiments.scenario import system_of
    from usmforce.ssp.read import SspFolder
    law = dict(spec["law"], **(law_overrides or {}))
    fmu = spec.get("controller_fmu")     # a controller FMU from elsewhere (loop_spec), else the variant's
    with SspFolder(system or system_of("native")) as folder:
        specs = component_specs(folder.ssd(spec["variant"] if fmu is None else None),
                                {"plant": spec["plant"], "controller": law, "reference": spec["reference"]},
                                controller_fmu=None if fmu is None else Path(fmu), keep_bindings=fmu is None,
                                ports=spec.get("ports"))
        delay = spec.get("command_delay", 0)
        result = simulate(specs, spec["stop"], spec["step"], mode=spec["mode"],
                          delays={"plant.u": delay} if delay else None, zero_start=spec.get("zero_start", False),
                          zero_inputs={k: ["controller.x", "controller.f"] for k in spec.get("dropout_steps", ())})
        result.meta["u_limit"] = u_limit(specs)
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


def task_cores(payload, rid: str, spec: dict, metrics_only: bool = False) -> dict:
    t0 = time.perf_counter()
    try:
        result, m = simulate_spec(spec)
    except Exception as exc:
        return {"ok": False, "metrics": None, "error": f"{type(exc).__name__}: {exc}", "files": {},
                "wall_s": time.perf_counter() - t0, "computed": stamp()}
    wall = time.perf_counter() - t0
    from usmforce.experiments.verdicts import judge
    judge(m)
    m.update({"scenario": rid, "variant": spec["variant"], "stop_time": spec["stop"], "step_size": spec["step"],
              "mode": spec["mode"], "engine": "cores", "wall_time_s": wall,
              "real_time_factor": spec["stop"] / wall if wall > 0 else None})
    files = {"metrics.json": (json.dumps(m, indent=2) + "\n").encode()}
    if not metrics_only:
        buf = io.StringIO()
        write_csv(buf, result.names, result.data)
        files["timeseries.csv"] = buf.getvalue().encode()
    return {"ok": True, "metrics": m, "error": None, "wall_s": wall, "computed": stamp(), "files": files}


