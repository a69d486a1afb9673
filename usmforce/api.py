"""The Python API: one call to run a scenario, a result with metrics, a DataFrame and a plot.

```python
import usmforce

r = usmforce.simulate("paper/base", changes={"controller.k_1": 0.2, "reference.shape": "step"}, stop_time=4)
print(r.metrics["measured"]["e_rms"])      # N, over the metrics window
r.plot("force.png")                         # force vs reference, error, command
df = r.to_pandas()                          # needs pandas (pip install pandas)
```

`simulate` takes what `usmforce run` takes: a scenario file (or a name under scenarios/, with or
without `.toml`) or a `usmforce.scenario.Scenario`, plus changes. Every change is checked by the
same code as a TOML file (`usmforce.scenario.from_dict`), so a wrong key or value is a
`usmforce.ScenarioError` naming the key, and reference shape names ("constant", "step", "ramp",
"scurve") work as in TOML.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usmforce.paths import check_name
from usmforce.experiments.scenario import COMPONENT_TABLES, KEYS, Scenario, ScenarioError, from_dict, load_raw, resolve, \
    to_table, with_flavour

from usmforce.experiments.metrics import METRIC_COLUMNS


@dataclass
class SimulationResult:
    """The outcome of `simulate`: the time series, their units, the metrics and the scenario run.

    `names` are the column names ("time", then "component.output"), `data` the rows (one per
    communication point, float64), `units` the unit of each column, `metrics` what `usmforce run`
    writes to metrics.json (errors in N, effort in V), `folder` the results folder when `out` was given.
    """
    scenario: Scenario
    names: list
    data: np.ndarray
    metrics: dict
    units: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    folder: Path | None = None
    wall_time: float = 0.0

    def __repr__(self) -> str:
        """One line: the run, its size, verdict and error (the scenario and provenance: .scenario, .provenance)."""
        from usmforce.experiments.run import run_title
        m = self.metrics.get("measured", {})
        err = f", e_rms {m['e_rms'] * 1e3:.3g} mN" if "e_rms" in m else ""
        span = f" over {self.data[0, 0]:g}..{self.data[-1, 0]:g} s" if len(self.data) else ""
        where = f", folder {str(self.folder)!r}" if self.folder is not None else ""
        return (f"<SimulationResult {run_title(self.metrics)}: {len(self.data)} rows x {len(self.names)} columns"
                f"{span}; {self.metrics.get('verdict', '?')}{err}{where}>")

    @property
    def verdict(self) -> str:
        """"stable", "degraded", "limit cycle" or "diverged" (usmforce.experiments.verdicts; why: metrics["verdict_reason"])."""
        return self.metrics["verdict"]

    @property
    def warnings(self) -> list:
        """Warnings about the run: saturation, a reference beyond the sensor range, a badly sampled reference."""
        return self.metrics["warnings"]

    @property
    def time(self) -> np.ndarray:
        """Time of every row [s]."""
        return self.data[:, 0]

    def column(self, name: str) -> np.ndarray:
        """One column by name, e.g. "plant.f", or by role when the components have other names
        ("plant.f" is the f of the component with the plant interface); KeyError naming the
        recorded columns otherwise."""
        from usmforce.cosim.master import column_index
        return self.data[:, column_index(self.names, self.meta.get("roles", {}), name)]

    __getitem__ = column

    @property
    def provenance(self) -> dict:
        """Versions, git commit, FMU sha256s, resolved parameters and master options of this run."""
        from usmforce.experiments import provenance
        return provenance.record(self.scenario, self.meta)

    def to_pandas(self):
        """The time series as a pandas DataFrame indexed by time [s]; column units in `df.attrs["units"]`.

        pandas is optional: without it this raises ImportError saying how to install it."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimulationResult.to_pandas() needs pandas, which is not installed: "
                              "pip install pandas (or use .data / .column(name) / .names)") from None
        df = pd.DataFrame(self.data[:, 1:], columns=self.names[1:], index=pd.Index(self.data[:, 0], name="time"))
        df.attrs["units"] = dict(self.units)
        return df

    def plot(self, path=None, title: str | None = None):
        """Force vs reference, tracking error and command over time (the per-run figure of
        `usmforce run`). With a path: writes the PNG (or SVG/PDF by suffix) and returns the path;
        without: returns the matplotlib Figure."""
        from usmforce.reports.plots import force_figure
        fig = force_figure(self, title=self.scenario.name if title is None else title,
                           window=self.scenario.metrics_window)
        if path is None:
            return fig
        import matplotlib.pyplot as plt
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return Path(path)




def _apply(raw: dict, changes: dict) -> None:
    """Dotted keys into the scenario table: "controller.k_1", "reference.shape", "parameter_sets.plant",
    or a top-level key ("variant", "mode", ...)."""
    for key, value in changes.items():
        if not isinstance(key, str) or not key:
            raise ScenarioError(f"set: keys are strings such as 'controller.k_1', got {key!r}")
        head, dot, tail = key.partition(".")
        tables = COMPONENT_TABLES + ("parameter_sets",)
        if head in tables:
            if not tail or "." in tail:
                raise ScenarioError(f"set: key {key!r}: {head!r} is a table; name one entry, e.g. '{head}.<name>'")
            if head == "parameter_sets" and isinstance(value, str):
                value = [value]
            raw.setdefault(head, {})[tail] = value
        elif dot:
            raise ScenarioError(f"set: key {key!r}: {head!r} is not a table (use one of "
                                f"{', '.join(tables)} with a dot, or a scenario key without)")
        elif head in KEYS and head not in ("base", "name"):
            raw[head] = list(value) if isinstance(value, tuple) else value
        else:
            raise ScenarioError(f"set: key {key!r}: not a scenario key; use 'component.parameter' "
                                f"({', '.join(COMPONENT_TABLES)}) or one of "
                                f"{', '.join(sorted(KEYS - {'base', 'name', *COMPONENT_TABLES}))}")


def _window_for(old: tuple, old_stop: float, new_stop: float) -> list:
    """The metrics window after a stop-time change: its end follows the stop time (if it was at the
    old stop time, or no longer fits); its start stays unless it no longer fits, then the default
    min(2 s, stop/2)."""
    t0, t1 = old
    if abs(t1 - old_stop) <= 1e-12 * max(1.0, old_stop) or t1 > new_stop:
        t1 = new_stop
    if t0 >= t1:
        t0 = min(2.0, new_stop / 2)
    return [t0, t1]


def _changes(changes, kw: dict) -> dict:
    """The changes argument, also as the earlier keyword `set=` (it shadowed Python's set; deprecated)."""
    if "set" in kw:
        import warnings
        warnings.warn("usmforce: the keyword set= is now changes= (the same dotted keys)", DeprecationWarning,
                      stacklevel=3)
        if changes is not None:
            raise TypeError("give changes= (or the deprecated set=), not both")
        changes = kw.pop("set")
    if kw:
        raise TypeError(f"unexpected keyword argument {next(iter(kw))!r}")
    return dict(changes or {})


def prepare(scenario_or_path, changes: dict | None = None, stop_time: float | None = None, mode: str | None = None,
            step_size: float | None = None, metrics_window=None, outputs=None, name: str | None = None,
            flavour: str | None = "auto", **deprecated) -> Scenario:
    """The checked Scenario `simulate` would run (same arguments); nothing is simulated.

    `flavour`: the FMUs, "python" (./ssp), "native" (./ssp/native) or "auto" (the default, as `usmforce run`'s:
    native when built and the scenario names no system or flavour of its own); None: as the scenario says.

    `changes` maps dotted keys to values: "controller.k_1", "plant.seed", "reference.shape" (a name
    such as "step" or its number), "parameter_sets.plant" (a .ssv name or a list), or any
    top-level scenario key ("variant", "command_delay", ...). When the stop time changes and no
    metrics window is given, the window follows: its end moves to the new stop time, its start
    stays (or becomes min(2 s, stop/2) if it no longer fits)."""
    if isinstance(scenario_or_path, Scenario):
        base_sc = scenario_or_path
        raw = to_table(base_sc)
        where = f"scenario {base_sc.name!r}" + (f" ({base_sc.path})" if base_sc.path else "")
        # from_dict checks this table again: a shape name set in Python is mapped as from TOML
        base_sc = from_dict(copy.deepcopy(raw), where)
    elif isinstance(scenario_or_path, (str, Path)):
        path = resolve(str(scenario_or_path))
        raw = load_raw(path)
        where = str(path)
        base_sc = from_dict(copy.deepcopy(raw), where)
    else:
        raise TypeError(f"scenario_or_path: a scenario file, a name under scenarios/ or a Scenario, "
                        f"got {type(scenario_or_path).__name__}")
    changes = _changes(changes, deprecated)
    if name is not None:
        check_name(name, "name")
    for key, value in (("stop_time", stop_time), ("mode", mode), ("step_size", step_size), ("name", name)):
        if value is not None:
            changes.pop(key, None)
            raw[key] = value
    name_given = raw.get("name")
    if "variant" in changes and "controller_fmu" not in changes and "controller_fmu" in raw:
        raise ScenarioError(f"{where}: set: variant = {changes['variant']!r} conflicts with the scenario's "
                            f"controller_fmu = {raw['controller_fmu']!r}, which replaces the variant's controller; "
                            f"use a scenario without controller_fmu to run a variant")
    _apply(raw, {k: v for k, v in changes.items() if k != "name"})
    if "name" in changes:
        raw["name"] = changes["name"]
    elif name_given is not None:
        raw["name"] = name_given
    if metrics_window is not None:
        raw["metrics_window"] = list(metrics_window)
    elif "metrics_window" not in changes:
        new_stop = raw.get("stop_time", base_sc.stop_time)
        if isinstance(new_stop, (int, float)) and not isinstance(new_stop, bool) and new_stop != base_sc.stop_time \
                and new_stop > 0:
            raw["metrics_window"] = _window_for(base_sc.metrics_window, base_sc.stop_time, float(new_stop))
    if outputs is not None:
        if isinstance(outputs, str) or not all(isinstance(o, str) for o in outputs):
            raise ScenarioError(f"outputs: a list of 'component.output' names, got {outputs!r}")
        raw["record"] = list(dict.fromkeys([*METRIC_COLUMNS, *outputs]))
    raw = with_flavour(raw, flavour, where)
    return from_dict(raw, f"{where} (with {', '.join(changes) or 'no changes'})" if changes else where)


def simulate(scenario_or_path, changes: dict | None = None, stop_time: float | None = None, mode: str | None = None,
             outputs=None, step_size: float | None = None, metrics_window=None, out=None, name: str | None = None,
             progress=None, flavour: str | None = "auto", figure: bool = False, **deprecated) -> SimulationResult:
    """Run a scenario with changes; return a `SimulationResult`.

    Args:
        scenario_or_path: a scenario file, a name under scenarios/ ("paper/base"), or a
            `usmforce.scenario.Scenario` (not modified).
        changes: dotted keys -> values (the keyword was `set=` before; it still works, with a
            DeprecationWarning), e.g. {"controller.k_1": 0.2, "reference.shape": "step",
            "plant.seed": 3, "variant": "ITSMC"} (see `prepare`).
        stop_time: run length [s]; the metrics window follows it unless `metrics_window` is given.
        mode: master order, "gauss-seidel" or "jacobi".
        outputs: "component.output" columns to record, besides the four the metrics need
            (reference.f_ref, controller.u, plant.f, plant.f_true); default: every output.
        step_size: communication step [s] (must divide the stop time).
        metrics_window: (t0, t1) [s] of the error statistics.
        out: a results folder: also write what `usmforce run --out` writes there (timeseries.csv,
            metrics.json, provenance.json, columns.json; force.png with `figure`) under the scenario's name.
        figure: with `out`, also draw the run's force.png there (or later: `result.plot(path)`).
        name: the run's name (its folder under `out`).
        progress: a callback (k, n) called after every hundredth step k of n (e.g.
            usmforce.progress.REPORTER.callback()); returning False stops the run there: the result holds the
            rows up to t_k, `result.meta["stopped_at"]` = t_k, and the metrics cover the part of the metrics
            window that ran (`metrics["stopped_at"]`).
        flavour: the FMUs, "python", "native" or "auto" (the default: native when built; see `prepare`); None:
            as the scenario says.

    Raises (docs/errors.md; the command line's exit 2 for the first three, 3 for RunError):
        ScenarioError: a wrong key or value, an override naming a parameter the FMU does not have
            (before anything runs).
        SspError: a wrong system (SSD, .ssv, an unknown variant).
        FmuError: a controller FMU that is missing or not the interface, or a value an FMU refuses at set-up.
        RunError: the run failed while simulating; with `out`, its rows and error.json are in
            `<out>/<name>.failed/`.
        usmforce.errors.ResultsFolderError: with `out`: another process writes `<out>/<name>/`, or a folder
            usmforce did not write has that name (never replaced), or `out` is a file (exit 2).
    """
    from usmforce.experiments.run import RunError, refused_error, run_metrics, run_scenario, simulate_scenario
    from usmforce.experiments.provenance import column_units
    sc = prepare(scenario_or_path, _changes(changes, deprecated), stop_time, mode, step_size, metrics_window, outputs,
                 name, flavour)
    if out is not None:
        try:
            o = run_scenario(sc, Path(out), progress=progress, figure=figure)
        except RunError as exc:
            raise exc.documented() from None
        res = o.result
        return SimulationResult(sc, list(res.names), res.data, o.metrics, column_units(res.names, res.meta),
                                res.meta, o.folder, o.wall)
    from usmforce.cosim.master import SimulationError
    from usmforce.errors import UsmforceError
    from usmforce.runtime.interface import ParameterError
    t0 = time.perf_counter()
    try:
        res = simulate_scenario(sc, progress)
    except SimulationError as exc:
        rows = len(exc.result.data)
        raise RunError(f"scenario {sc.name!r} ({sc.path}): {exc} ({rows} rows computed; pass out= to keep them)",
                       refused=not rows).documented() from None
    except (UsmforceError, ParameterError) as exc:  # refused at set-up; anything else is a bug
        raise refused_error(sc, exc).documented() from None
    wall = time.perf_counter() - t0
    return SimulationResult(sc, list(res.names), res.data, run_metrics(sc, res, wall),
                            column_units(res.names, res.meta), res.meta, None, wall)
