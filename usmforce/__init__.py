"""usmforce: FMI co-simulation of robust force-tracking impedance control (Liang et al., IROS 2020).

The Python API (usmforce.api):

- `simulate(scenario_or_path, set=..., stop_time=..., mode=..., outputs=...)` runs a scenario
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
from usmforce.version import __version__  # noqa: E402

__all__ = ["simulate", "prepare", "load_scenario", "run_suite", "SimulationResult", "Scenario", "ScenarioError",
           "RunError", "UsmforceError", "__version__"]

from usmforce.api import SimulationResult, prepare, simulate  # noqa: E402
from usmforce.errors import UsmforceError  # noqa: E402
from usmforce.experiments.run import RunError  # noqa: E402
from usmforce.experiments.scenario import Scenario, ScenarioError  # noqa: E402
from usmforce.studies.suite import run_suite  # noqa: E402


def load_scenario(path):
    """A scenario file (or a name under scenarios/, with or without .toml) as a checked `Scenario`."""
    from usmforce.experiments.scenario import load, resolve
    return load(resolve(str(path)))
