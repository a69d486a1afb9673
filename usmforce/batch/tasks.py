"""One run in a worker through the FMU co-simulation (`task_fmu`): its result (metrics, files as bytes, where and
when it ran) goes back to the client, which writes it; and a scenario's closed loop as a spec (`loop_spec`) that
the tuner's evaluations run through the native FMUs (`simulate_spec_fmus`)."""
from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time
import traceback
from pathlib import Path

from usmforce.batch.bundle import bundle_root, localize
from usmforce.errors import error_record
from usmforce.experiments.scenario import dropout_steps, from_dict


def stamp() -> dict:
    """Where and when a result was computed."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "time_ns": time.time_ns()}


def task_fmu(payload, rid: str, tables: tuple, metrics_only: bool = False) -> dict:
    """One run through the FMU co-simulation (usmforce.experiments.run.run_scenario) in a private folder: `tables`,
    the run's scenario table and its plan's (make_bundle), the plan's FMUs in the bundle."""
    from usmforce.experiments.run import RunError, RunPlan, run_scenario
    root = bundle_root(payload)
    tmp = Path(tempfile.mkdtemp(prefix="usmforce_run_"))
    try:
        t0 = time.perf_counter()
        record = None
        try:
            table, plan_table = tables
            sc = from_dict(table, f"run {rid}", name=rid)
            sc.name = rid
            run_plan = RunPlan.from_table(localize(plan_table, root))
            o = run_scenario(sc, tmp, metrics_only=metrics_only, run_plan=run_plan)   # (figures: once, for all runs)
            folder, metrics = o.folder, o.metrics
        except RunError as exc:
            folder, metrics, record = tmp / f"{rid}.failed", None, error_record(exc)
        except Exception as exc:  # anything else is recorded as this run's failure (a bug), not the batch's
            folder, metrics, record = None, None, error_record(exc, traceback.format_exc())
        files = {}
        if folder is not None and folder.is_dir():
            files = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name != "error.json"}
        return {"ok": record is None, "metrics": metrics, "error": None if record is None else record["error"],
                "error_record": record, "files": files, "wall_s": time.perf_counter() - t0, "computed": stamp()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def loop_spec(sc) -> dict:
    """A scenario's closed loop as simulate_spec_fmus (the native FMUs) and the tests' oracle on the cores take it:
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


def simulate_spec_fmus(spec: dict, law_overrides: dict | None = None, system=None):
    """(Result, metrics) of a core spec through the FMUs of `system` (default ./ssp/native) in the
    project's master: the same parameter values, timing options and rows as the pure cores' loop
    (usmforce.cosim.cores; bit for bit: tests/system/test_master.py, tests/native); raises on failure."""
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
