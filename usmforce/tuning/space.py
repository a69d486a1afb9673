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


def law_module(law: str):
    import importlib
    from usmforce.controllers import LAWS
    if law not in LAWS:
        raise ScenarioError(f"unknown controller {law!r}; registered: {', '.join(LAWS)}")
    return importlib.import_module(LAWS[law].__module__)


def law_table(law: str):
    return law_module(law).PARAMETERS


def bounds_for(law: str) -> tuple:
    """The search bounds: the table above for the paper's laws; any other law (e.g. one written
    with `usmforce new-controller`) declares `TUNE_BOUNDS` in its module, same format."""
    if law in BOUNDS:
        return BOUNDS[law]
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
