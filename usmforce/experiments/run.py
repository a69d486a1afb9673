"""Running one scenario, writing results that survive later failures.

`run_scenario` writes, into its own folder: `timeseries.csv` (FMPy-style CSV: quoted header,
"time" first), `metrics.json` and `force.png`. The folder is written under a temporary name and
renamed when complete, so a folder that exists is whole. A run that fails writes what it has
(the rows computed before the failure and `error.json`) into `<name>.failed/` and raises
`RunError`; `<name>/` keeps the last successful result, and other runs' folders are never touched.

"""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from usmforce.errors import EXIT_FAILED, EXIT_USAGE, MissingDataError, UsmforceError, error_record
from usmforce.runtime.interface import ParameterError
from usmforce.files import check_replaceable, named, not_regular, partial_folder, remove_folder, remove_stale_partials, replace_folder, \
    results_lock, write_csv
from usmforce.paths import check_name
from usmforce.progress import LOG
from usmforce.experiments import metrics as metrics_mod, provenance, verdicts
from usmforce.fmi.fmu import FmuError
from usmforce.cosim.master import SimulationError, simulate
from usmforce.experiments.scenario import Scenario, ScenarioError, dropout_steps
from usmforce.ssp.read import SspFolder, read_ssv
from usmforce.ssp import SspError
from usmforce.cosim.system import component_specs



class RunError(UsmforceError, RuntimeError):
    """A run failed; its folder holds the partial result and error.json.

    `refused` is True when it failed before the first communication point (the set-up was refused:
    a wrong file, name or parameter value; exit code 2), False when it failed while simulating (3).
    `kind` is the class of a refused run's error (ScenarioError, SspError, FmuError): the Python API
    raises that class (docs/errors.md)."""

    def __init__(self, message: str = "", refused: bool = False, kind: type | None = None):
        super().__init__(message)
        self.refused = refused
        self.kind = kind or (FmuError if refused else RunError)

    def documented(self) -> UsmforceError:
        """The error as docs/errors.md names it: a refused run as its input error's class, else itself."""
        return self.kind(str(self)) if self.refused else self

    @property
    def exit_code(self) -> int:
        return EXIT_USAGE if self.refused else EXIT_FAILED


@dataclass
class Outcome:
    scenario: Scenario
    folder: Path
    metrics: dict
    wall: float
    result: object = None     # the master's Result (names, data, meta)
    replaced: bool = False    # the folder held an earlier result of that name, now replaced


def parameter_overrides(sc: Scenario, folder: SspFolder, origins: dict | None = None) -> dict:
    """Parameter sets (in order), then the scenario's own overrides, per component.

    origins, if given, is filled with component -> {parameter: .ssv file} for error messages."""
    out = {}
    origins = {} if origins is None else origins
    for comp, names in sc.parameter_sets.items():
        for name in names:
            path = Path(name) if name.endswith(".ssv") else folder.root / "resources" / f"{name}.ssv"
            why = not_regular(path)
            if why is not None:
                raise ScenarioError(f"{sc.path}: parameter set {name!r} for {comp!r}: "
                                    + (f"no such .ssv ({path})" if why == "no such file" else f"{path}: {why}"))
            values = read_ssv(path)
            out.setdefault(comp, {}).update(values)
            origins.setdefault(comp, {}).update(dict.fromkeys(values, path))
    for comp, values in sc.overrides.items():
        out.setdefault(comp, {}).update(values)
        for name in values:
            origins.get(comp, {}).pop(name, None)
    return out


def system_roles(sc: Scenario, folder: SspFolder) -> tuple:
    """(SystemDescription, role -> component name) of a scenario: the roles found by interface, or
    as the scenario's `roles` table names them."""
    desc = folder.ssd(sc.variant if sc.controller_fmu is None else None)
    try:
        return desc, desc.roles(sc.roles)
    except SspError:
        component_specs(desc)   # a connector its FMU lacks is the more precise message
        raise


def scenario_specs(sc: Scenario, folder: SspFolder, roles: dict | None = None, desc=None) -> list:
    """The master's ComponentSpecs of a scenario in an open SSP folder (their paths live as long as it).
    The scenario's [plant], [controller], [reference] tables and parameter sets go to the components
    with those roles. desc, roles: the scenario's system and roles when the caller has them (system_roles)."""
    if desc is None or roles is None:
        desc, found = system_roles(sc, folder)
        roles = roles or found
    # a controller_fmu from elsewhere gets its own defaults, not the SSD variant's gain set
    origins = {}
    by_role = parameter_overrides(sc, folder, origins)
    return component_specs(desc, {roles[r]: v for r, v in by_role.items()}, controller_fmu=sc.controller_fmu,
                           keep_bindings=sc.controller_fmu is None,
                           origins={roles[r]: v for r, v in origins.items()}, roles=roles, ports=sc.ports)


#: how far (a factor either way) an override may be from the value it replaces before unit_slips names it
FAR = 100.0


def unit_slips(sc: Scenario, desc, roles: dict) -> list:
    """Lines naming the scenario's values that look like a unit slip: its step_size FAR times the paper's 1 ms or
    more, and each [plant]/[controller]/[reference] override FAR times (or 1/FAR of) the value it replaces (the
    system's binding, else the FMU's start value), a factor near 1000 named as a likely ms/mm/mN slip. The run
    goes on: a value far from the default may be meant. A value of the other sign is left to the FMU's checks."""
    from usmforce.cosim.system import model_variables
    from usmforce.experiments.paper import STEP
    notes = []

    def far(what, value, base, unit):
        r = value / base
        if FAR > r > 1.0 / FAR or r < 0.0:   # (a sign flip is no unit slip: the FMU's range check has it)
            return
        slip = " a factor near 1000: a unit slip (ms, mm, mN given in s, m, N, or the reverse)?" \
            if 500.0 <= r <= 2000.0 or 1 / 2000.0 <= r <= 1 / 500.0 else " check the value and its unit."
        times = f"{r:,.0f} times" if r > 1 else f"1/{1 / r:,.0f} of"
        notes.append(f"warning: {what} = {value:g}{unit} is {times} the value it replaces ({base:g}{unit}):{slip}")

    if sc.step_size >= FAR * STEP:
        far("step_size", sc.step_size, STEP, " s")
    for role, values in sc.overrides.items():
        comp = desc.components.get(roles.get(role, role))
        if comp is None:
            continue
        fmu = sc.controller_fmu if role == "controller" and sc.controller_fmu is not None else comp.source
        variables = model_variables(fmu)
        for name, value in values.items():
            v = variables.get(name)
            base = comp.parameters.get(name) if fmu == comp.source else None
            if base is None and v is not None and v.start is not None:
                base = v.start
            try:
                value, base = float(value), float(base)
            except (TypeError, ValueError):
                continue
            if value != 0.0 and base != 0.0 and all(map(math.isfinite, (value, base))):
                far(f"{role}.{name}", value, base, f" {v.unit}" if v is not None and v.unit else "")
    return notes


@dataclass
class RunPlan:
    """A scenario resolved once against its system: the SSD read, the roles found, the parameter sets and overrides
    merged into each component's values, the FMUs named (plan). A batch's client makes it (the check of every
    run), its bundle ships the FMUs it names, its worker runs it as it is (RunPlan.table / from_table, the FMU
    paths moved into the worker's bundle), its provenance records it; a single run makes it and runs it."""
    roles: dict          # role -> component
    specs: list          # the master's ComponentSpecs (usmforce.cosim.master)
    notes: list          # likely unit slips (unit_slips), said before the run
    inputs: dict = dataclasses.field(default_factory=dict)   # file -> sha256 of what it was made from (input_hashes)

    def table(self) -> dict:
        """The plan as JSON-able data (FMU paths as strings)."""
        return {"roles": dict(self.roles), "notes": list(self.notes),
                "specs": [{"name": s.name, "fmu": str(s.fmu), "parameters": dict(s.parameters),
                           "outputs": list(s.outputs), "inputs": [list(i) for i in s.inputs],
                           "ports": dict(s.ports), "scales": dict(s.scales)} for s in self.specs]}

    @staticmethod
    def from_table(t: dict) -> "RunPlan":
        from usmforce.cosim.master import ComponentSpec
        specs = [ComponentSpec(s["name"], Path(s["fmu"]), dict(s["parameters"]), list(s["outputs"]),
                               [tuple(i) for i in s["inputs"]], dict(s["ports"]), dict(s["scales"]))
                 for s in t["specs"]]
        return RunPlan(dict(t["roles"]), specs, list(t["notes"]))

    def with_values(self, sc: Scenario) -> "RunPlan":
        """This plan for another run of the same system, variant, controller FMU, parameter sets, roles, ports and
        override names (a sweep's runs differ in the override values): those values set on copies."""
        by_comp = {self.roles.get(r, r): v for r, v in sc.overrides.items()}
        specs = [dataclasses.replace(s, parameters={**s.parameters, **by_comp.get(s.name, {})}) for s in self.specs]
        return RunPlan(self.roles, specs, [], self.inputs)


def plan(sc: Scenario, folder: SspFolder, hashes: bool = False) -> RunPlan:
    """The scenario resolved in an open SSP folder (its FMU paths live as long as the folder): RunPlan; with
    `hashes`, the sha256 of every file it reads too (a batch records them with each run)."""
    desc, roles = system_roles(sc, folder)
    specs = scenario_specs(sc, folder, roles, desc)
    return RunPlan(roles, specs, unit_slips(sc, desc, roles), provenance.input_hashes(sc, folder, desc) if hashes else {})


def simulate_scenario(sc: Scenario, progress=None, run_plan: RunPlan | None = None):
    """Run a scenario (as resolved in `run_plan`, else resolved now); returns the master's Result (raises
    SimulationError with partial rows). Its columns are named by component; `meta["roles"]` maps the roles to them,
    so that `column("plant.f")` finds the plant's f whatever the plant is called."""
    if run_plan is None:
        with SspFolder(sc.system) as folder:
            return simulate_scenario(sc, progress, plan(sc, folder))
    for line in run_plan.notes:
        LOG.warning("%s: %s", sc.name, line)
    roles, specs = run_plan.roles, run_plan.specs
    record = None if sc.record is None else \
        [role_column(roles, c) for c in dict.fromkeys([*metrics_mod.METRIC_COLUMNS, *sc.record])]
    result = simulate(specs, sc.stop_time, sc.step_size, mode=sc.mode, record=record, progress=progress,
                      **timing_options(sc, specs, roles))
    result.meta["roles"] = roles
    result.meta["u_limit"] = u_limit(specs, roles["controller"])
    from usmforce.experiments.provenance import components
    result.meta["components"] = components(specs)  # FMU hashes, resolved parameters, units (provenance)
    return result


def role_column(roles: dict, name: str) -> str:
    """A column named by role ("plant.f") as the component's column ("MyStage.f"); other names as given."""
    comp, dot, var = name.partition(".")
    return f"{roles[comp]}.{var}" if dot and comp in roles else name


def u_limit(specs, controller: str = "controller") -> float:
    """The controller's actuator limit u_max [V]: as set, else its FMU's start value, else 10 V."""
    from usmforce.experiments.metrics import U_LIMIT
    from usmforce.cosim.system import model_variables
    for s in specs:
        if s.name == controller:
            if "u_max" in s.parameters:
                return float(s.parameters["u_max"])
            v = model_variables(s.fmu).get("u_max")
            if v is not None and v.start is not None:
                return float(v.start)
    return U_LIMIT


def timing_options(sc: Scenario, specs, roles: dict) -> dict:
    """The master's timing options of a scenario: `command_delay` on every input wired to the
    controller's output u, `dropout` on every controller input wired to the plant (x, f)."""
    wired = [(s.name, inp, src, out) for s in specs for inp, src, out in s.inputs]
    ctl, plant = roles["controller"], roles["plant"]
    delays = {f"{c}.{i}": sc.command_delay for c, i, src, out in wired
              if src == ctl and out == "u"} if sc.command_delay else {}
    sensors = [f"{c}.{i}" for c, i, src, _ in wired if c == ctl and src == plant]
    zero = {k: sensors for k in dropout_steps(sc)}
    return {"delays": delays, "zero_start": sc.zero_start, "zero_inputs": zero}


def run_scenario(sc: Scenario, out_dir: Path, progress=None, metrics_only: bool = False,
                 figure: bool = False, run_plan: RunPlan | None = None) -> Outcome:
    """Run a scenario into out_dir/<name>/ (timeseries.csv, metrics.json, provenance, columns.json; with figure,
    force.png, which costs several times a native run's whole simulation (matplotlib: its import and the drawing),
    so it is drawn where asked: `usmforce run --figure`, `usmforce plot FOLDER` later; metrics_only: no time
    series and no figure, for large batches). A failure raises RunError after writing
    <name>.failed/ (the rows computed so far, error.json); a write the machine refuses (disk full), an OSError
    naming out_dir/<name>. The name must be a name (usmforce.paths.check_name: the folder stays in out_dir), the
    results folder is locked while the run writes it (usmforce.files.results_lock: a second run of that name is
    refused), and a folder of that name usmforce did not write is refused, not replaced."""
    out_dir = Path(out_dir)
    check_name(sc.name, f"scenario ({sc.path}): key 'name'")
    with results_lock(out_dir, sc.name, f"usmforce run {sc.name}"), named(out_dir / sc.name):
        remove_stale_partials(out_dir, sc.name)
        remove_stale_partials(out_dir, f"{sc.name}.failed")
        for folder in (out_dir / sc.name, out_dir / f"{sc.name}.failed"):   # refused before simulating
            check_replaceable(folder)
        return _run_into(sc, out_dir, progress, metrics_only, figure and not metrics_only, run_plan)


def _run_into(sc: Scenario, out_dir: Path, progress, metrics_only: bool, figure: bool, run_plan=None) -> Outcome:
    final = out_dir / sc.name
    failed = out_dir / f"{sc.name}.failed"
    tmp = partial_folder(out_dir, sc.name)
    t0 = time.perf_counter()
    try:
        try:
            result = simulate_scenario(sc, progress, run_plan)
        except SimulationError as exc:
            write_csv(tmp / "timeseries.csv", exc.result.names, exc.result.data)
            kept = f" ({len(exc.result.data)} rows kept in {failed})" if len(exc.result.data) else ""
            raise RunError(f"scenario {sc.name!r} ({sc.path}): {exc}{kept}", refused=not len(exc.result.data)) from None
        except (UsmforceError, ParameterError) as exc:  # refused at set-up; anything else is a bug
            raise refused_error(sc, exc) from None
        wall = time.perf_counter() - t0
        if not metrics_only:
            write_csv(tmp / "timeseries.csv", result.names, result.data)
        m = run_metrics(sc, result, wall)
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2) + "\n")
        write_provenance(tmp, sc, result)
        if figure:
            draw_force(result, m, tmp / "force.png")
    except RunError as exc:
        doc = {"scenario": sc.name, **error_record(exc), "refused": exc.refused}
        (tmp / "error.json").write_text(json.dumps(doc, indent=2) + "\n")
        try:
            replace_folder(tmp, failed)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    replaced = final.is_dir()
    try:
        replace_folder(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    remove_folder(failed)
    return Outcome(sc, final, m, wall, result, replaced)


def read_run(folder: Path):
    """(Result, metrics) of a run folder written by run_scenario: the time series with the component roles
    of its provenance (so that "plant.f" finds a renamed plant's column) and metrics.json."""
    from usmforce.cosim.master import Result
    from usmforce.files import read_csv
    folder = Path(folder)
    for name in ("timeseries.csv", "metrics.json"):
        if not (folder / name).is_file():
            raise MissingDataError(f"{folder}: no {name} (not a run folder, or a run written with --metrics-only)")
    names, data = read_csv(folder / "timeseries.csv")
    prov = folder / "provenance.json"
    roles = json.loads(prov.read_text()).get("roles", {}) if prov.is_file() else {}
    return Result(names, data, {"roles": roles}), json.loads((folder / "metrics.json").read_text())


def plot_run(folder: Path, fmt: str = "png") -> Path:
    """Draw a run folder's force figure (force.<fmt>) from its files (batches and suites draw none per run)."""
    result, m = read_run(folder)
    return draw_force(result, m, Path(folder) / f"force.{fmt}")


def draw_force(result, m: dict, path: Path) -> Path:
    """A run's force figure from its result and metrics.json: titled run_title(m), the metrics window shaded, the
    contact transient zoomed for a contact run."""
    from usmforce.reports.plots import contact_zoom, force_plot
    zoom = contact_zoom(m, m["stop_time"]) if m.get("contact") else None
    force_plot(result, path, title=run_title(m), window=m["window"], zoom=zoom)
    return path


def run_title(m: dict) -> str:
    """A run's title from its metrics.json: its name, controller, master order and FMUs (read from the FMUs that
    ran), so that two runs that differ only in those do not look alike."""
    return f"{m['scenario']}: {Path(str(m['variant'])).stem}, {m['mode']}, {m.get('flavour', '(not recorded)')} FMUs"


def refused_error(sc: Scenario, exc: Exception) -> RunError:
    """The RunError of a run whose set-up refused it with `exc` (a UsmforceError, or a model's ParameterError:
    reported as a ScenarioError, a scenario value)."""
    return RunError(f"scenario {sc.name!r} ({sc.path}): {exc}", refused=True,
                    kind=type(exc) if isinstance(exc, UsmforceError) else ScenarioError)


def run_metrics(sc: Scenario, result, wall: float) -> dict:
    """metrics.json of a run: usmforce.experiments.metrics over the scenario's window, the run's
    verdict (usmforce.experiments.verdicts; `verdict_reason` when it is not stable), warnings about
    its inputs, and the run's settings."""
    window, stopped = sc.metrics_window, result.meta.get("stopped_at")
    if stopped is not None:   # a run its progress callback stopped: the part of the window that ran
        window = (min(window[0], stopped), min(window[1], stopped))
    m = metrics_mod.compute(result, window, sc.settle_band)
    if stopped is not None:
        m["stopped_at"] = stopped
    verdicts.judge(m)
    comps, roles = result.meta.get("components", {}), result.meta.get("roles", {})
    params = {r: comps.get(roles.get(r, r), {}).get("parameters", {}) for r in ("plant", "reference")}
    m["warnings"] = verdicts.input_warnings(m, float(max(abs(result.column("reference.f_ref")))),
                                            params["plant"], params["reference"], sc.step_size)
    m.update({"scenario": sc.name, "variant": sc.variant if sc.controller_fmu is None else str(sc.controller_fmu),
              "flavour": provenance.flavour(comps),
              "stop_time": sc.stop_time, "step_size": sc.step_size, "mode": sc.mode,
              "command_delay": sc.command_delay, "zero_start": sc.zero_start, "dropout": list(sc.dropout),
              "wall_time_s": wall,
              "real_time_factor": sc.stop_time / wall if wall > 0 else None})
    return m


def write_provenance(folder: Path, sc: Scenario, result) -> None:
    """provenance.json (versions, commit, FMU sha256s, resolved parameters, seeds, master options)
    and columns.json (unit of every CSV column) into a run's folder (usmforce.experiments.provenance)."""
    doc = provenance.record(sc, result.meta)
    (Path(folder) / "provenance.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    units = provenance.column_units(result.names, result.meta)
    (Path(folder) / "columns.json").write_text(json.dumps(
        {"file": "timeseries.csv", "columns": [{"name": n, "unit": units[n]} for n in result.names]}, indent=2) + "\n")
