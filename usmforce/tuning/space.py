"""The search space of the tuner: each law's gains with bounds and scale (the table in usmforce.tuning.tune's docstring), and the optimiser's population for a budget."""
from __future__ import annotations

from usmforce.experiments.scenario import ScenarioError

BOUNDS = {
    "BCITSMC": (("k_1", 1e-3, 0.3, "log"), ("k_2", 1e-3, 1.0, "log"), ("rho", 0.1, 0.98, "lin"),
                ("xi_1", 10.0, 1000.0, "log"), ("xi_2", 10.0, 1000.0, "log"),
                ("lambda_1", 25.0, 25000.0, "log"), ("lambda_2", 25.0, 25000.0, "log"),
                ("gamma", 10.0, 1e5, "log"), ("K_s_max", 1.0, 100.0, "log")),
    "ITSMC": (("k_1", 1e-3, 0.1, "log"), ("k_2", 1e-3, 1.0, "log"), ("rho", 0.1, 0.98, "lin"),
              ("Lambda", 0.0, 200.0, "lin"), ("gamma", 1.0, 1e4, "log"), ("K_s_max", 0.03, 1.0, "log"),
              ("K_s0", 1e-3, 0.03, "log")),
    "SMCC": (("k_s", 0.5, 50.0, "log"), ("d", 1e-3, 0.2, "log"), ("alpha", 0.1, 80.0, "log")),
    "PIDC": (("K_P", 2e3, 2e5, "log"), ("K_I", 2e4, 2e6, "log"), ("K_D", 5.0, 1500.0, "log")),
}


_FMU_SPACES = {}    # a controller FMU's path -> (its parameters as Vars, the bounds): set by fmu_space


def is_fmu(law) -> bool:
    """Whether the controller under tuning is a controller FMU (a path), not a registered law."""
    return str(law).endswith(".fmu")


def label(law) -> str:
    """The name a tuning writes under: the law's, or a controller FMU's file name without .fmu."""
    from pathlib import Path
    return Path(law).stem if is_fmu(law) else law


def fmu_space(fmu, tune: list) -> str:
    """Register the search space of a controller FMU and return its key (the resolved path): `tune` names the
    parameters to search, each "NAME" (bounds: the FMU's min and max) or "NAME=LO:HI" or "NAME=LO:HI:log|lin"
    (default scale: log when 0 < LO and HI >= 10 LO). ScenarioError naming the entry for an unknown or non-tunable
    name, missing or wrong bounds."""
    from pathlib import Path
    from fmpy import read_model_description
    from usmforce.runtime.interface import PARAMETER, Var
    key = str(Path(fmu).resolve())
    if not tune:
        raise ScenarioError(f"{fmu}: name the parameters to tune (--tune NAME or NAME=LO:HI[:log|lin])")
    md = read_model_description(key)
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter" and v.type in ("Real", "Float64")}
    table, bounds = [], []
    for entry in tune:
        name, eq, spec = str(entry).partition("=")
        v = params.get(name)
        if v is None:
            from usmforce.errors import close_matches
            raise ScenarioError(f"--tune {entry}: {Path(fmu).name} has no Real parameter {name!r}"
                                + close_matches(name, params))
        parts = spec.split(":") if eq else []
        try:
            lo, hi = (float(parts[0]), float(parts[1])) if parts else (float(v.min), float(v.max))
        except (TypeError, ValueError, IndexError):
            raise ScenarioError(f"--tune {entry}: give its bounds as {name}=LO:HI (the FMU declares "
                                f"{'no min/max' if v.min is None or v.max is None else 'them, but they are not numbers'})") from None
        scale = parts[2] if len(parts) > 2 else ("log" if 0 < lo and hi >= 10 * lo else "lin")
        if scale not in ("log", "lin") or not lo < hi or (scale == "log" and lo <= 0):
            raise ScenarioError(f"--tune {entry}: need LO < HI (and 0 < LO for log scale), scale log or lin")
        start = float(v.start) if v.start is not None else lo
        table.append(Var(name, PARAMETER, v.unit or "", start, v.description or name, f"{Path(fmu).name}",
                         lo=lo, hi=hi))
        bounds.append((name, lo, hi, scale))
    _FMU_SPACES[key] = (tuple(table), tuple(bounds))
    return key


def law_module(law: str):
    import importlib
    from usmforce.controllers import LAWS
    if law not in LAWS:
        raise ScenarioError(f"unknown controller {law!r}; registered: {', '.join(LAWS)}")
    return importlib.import_module(LAWS[law].__module__)


def law_table(law: str):
    if is_fmu(law):
        return _FMU_SPACES[str(law)][0]
    return law_module(law).PARAMETERS


def bounds_for(law: str) -> tuple:
    """The search bounds: the table above for the paper's laws; any other law (e.g. one written
    with `usmforce new-controller`) declares `TUNE_BOUNDS` in its module, same format."""
    if law in BOUNDS:
        return BOUNDS[law]
    if is_fmu(law):
        return _FMU_SPACES[str(law)][1]
    found = getattr(law_module(law), "TUNE_BOUNDS", None)
    if not found:
        raise ScenarioError(f"controller {law!r} has no search bounds: add TUNE_BOUNDS = ((name, lo, hi, "
                            f"'log'|'lin'), ...) to its module (see usmforce.tuning.tune)")
    return tuple(found)


def check_bounds(law: str) -> None:
    """Each bound must be admissible for the law's table (raises ScenarioError)."""
    table = {v.name: v for v in law_table(law)}
    for name, lo, hi, scale in bounds_for(law):
        if name not in table:
            raise ScenarioError(f"usmforce.tuning.space.BOUNDS[{law!r}]: {law} has no parameter {name!r}")
        for b in (lo, hi):
            msg = table[name].check(b)
            if msg:
                raise ScenarioError(f"usmforce.tuning.space.BOUNDS[{law!r}] {name}: bound {b!r} not admissible: {msg}")
        if not lo < hi or (scale == "log" and lo <= 0):
            raise ScenarioError(f"usmforce.tuning.space.BOUNDS[{law!r}] {name}: need 0 < lo < hi for log scale, lo < hi")


def population(budget: int) -> tuple:
    """(P, G): members and generations for a budget of N simulations: P (G + 1) <= N."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 10:
        raise ScenarioError(f"--budget {budget!r}: need a whole number of simulations >= 10")
    p = max(5, min(20, budget // 5))
    return p, budget // p - 1
