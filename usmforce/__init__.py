"""usmforce: FMI co-simulation of robust force-tracking impedance control (Liang et al., IROS 2020).

The Python API (usmforce.api):

- `simulate(scenario_or_path, changes=..., stop_time=..., mode=..., outputs=...)` runs a scenario
  with changes and returns a `SimulationResult` (`.metrics`, `.to_pandas()`, `.plot()`,
  `.column(name)`, `.units`, `.provenance`);
- `prepare(...)`: the checked `Scenario` the same arguments give, without running it;
- `load_scenario(path)`: a scenario file as a `Scenario`;
- `run_suite(name)`: a suite (scenarios/suites/NAME.toml) into ./results/NAME/ with its table.md;
- errors: `ScenarioError` (bad input, named key), `RunError` (a run failed).

Everything else is in the subpackages, one per concern (docs/architecture.md): `runtime`, `plant`,
`controllers` (what ships inside the FMUs), `fmi`, `ssp`, `cosim`, `reports`, `experiments`,
`batch`, `studies`, `tuning`, `tools`; the command line is `usmforce --help`.
"""
from usmforce.version import __version__

__all__ = ["simulate", "prepare", "load_scenario", "run_suite", "SimulationResult", "Scenario", "ScenarioError",
           "RunError", "UsmforceError", "__version__"]

#: The API's names and the module each comes from: imported when first used (PEP 562), so that the command line
#: and a batch's worker processes import only what they run (`import usmforce.batch` no longer imports the API,
#: the suites and matplotlib's dependents).
_LAZY = {"simulate": "usmforce.api", "prepare": "usmforce.api", "SimulationResult": "usmforce.api",
         "UsmforceError": "usmforce.errors", "RunError": "usmforce.experiments.run",
         "Scenario": "usmforce.experiments.scenario", "ScenarioError": "usmforce.experiments.scenario",
         "run_suite": "usmforce.studies.suite"}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'usmforce' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


def load_scenario(path):
    """A scenario file (or a name under scenarios/, with or without .toml) as a checked `Scenario`."""
    from usmforce.experiments.scenario import load, resolve
    return load(resolve(str(path)))
