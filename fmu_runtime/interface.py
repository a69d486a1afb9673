"""Variable tables: the single source of every FMU's interface.

Each FMU (plant, reference, each controller) declares its variables once, as a tuple of `Var`.
The same table drives the pythonfmu registration (`usmforce.fmislave`), the modelDescription
units and structure (`usmforce.build`), the SSD connectors (`usmforce.ssp`), the parameter docs
(`usmforce.docs`) and the range checks on every parameter value.

Pure Python, no dependencies: this module is shipped inside every FMU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Optional

PARAMETER = "parameter"
INPUT = "input"
OUTPUT = "output"
REAL = "Real"
INTEGER = "Integer"

# SI base-unit exponents (FMI 2.0 section 2.2.2, SSP ssc:BaseUnit) of the units used by the tables.
BASE_UNITS = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m": {"kg": 1, "s": -2},
    "N.kg/(m.s2)": {"kg": 2, "s": -4},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/N": {"m": 1, "s": -1, "A": -1},
    "V/m": {"kg": 1, "m": 1, "s": -3, "A": -1},
    "V.s/m": {"kg": 1, "m": 1, "s": -2, "A": -1},
    "V/(m.s)": {"kg": 1, "m": 1, "s": -4, "A": -1},
    "V/(N.s)": {"m": 1, "s": -2, "A": -1},
    "N/V": {"s": 1, "A": 1, "m": -1},
    "1": {},
}
# Units whose exponent depends on a parameter (the Hunt-Crossley N/m^n, N.s/m^(n+1); k_2's
# (m/s)^(1-rho)) have no base-unit form and are written as plain unit names.


@dataclass(frozen=True)
class Var:
    """One FMU variable (SI units).

    `lo`/`hi` are the admissible bounds; `lo_open`/`hi_open` make a bound strict.
    `source` says where a parameter value comes from (datasheet, paper, or estimate: reasoning).
    """

    name: str
    causality: str
    unit: str
    start: float
    description: str
    source: str = ""
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    type: str = REAL

    def admissible(self) -> str:
        """Human-readable admissible range, e.g. '(0, inf)' or '[1, 3]'."""
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if (self.lo is None or self.lo_open) else "["
        right = ")" if (self.hi is None or self.hi_open) else "]"
        return f"{left}{lo}, {hi}{right}"

    def check(self, value) -> Optional[str]:
        """Return an error message if `value` is not admissible, else None."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            return f"{self.name} = {value!r} is not a number"
        if not math.isfinite(v):
            return f"{self.name} = {v!r} is not finite"
        if self.type == INTEGER and v != int(v):
            return f"{self.name} = {v!r} must be an integer"
        bad_lo = self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo))
        bad_hi = self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi))
        if bad_lo or bad_hi:
            unit = f" {self.unit}" if self.unit and self.unit != "1" else ""  # no "rho = 1.5 1 is ..."
            return f"{self.name} = {v!r}{unit} is outside its admissible range {self.admissible()}"
        return None


class ParameterError(ValueError):
    """A parameter value or combination is not admissible; the message names the variable."""


def defaults(table: Iterable[Var], causality: str = PARAMETER) -> dict:
    """Start values of the variables of one causality, by name."""
    return {v.name: v.start for v in table if v.causality == causality}


def by_name(table: Iterable[Var]) -> dict:
    return {v.name: v for v in table}


def check_values(table: Iterable[Var], values: Mapping[str, float]) -> dict:
    """Validate parameter values against a table; unknown names and bad values raise."""
    known = {v.name: v for v in table if v.causality == PARAMETER}
    out = defaults(known.values())
    for name, value in values.items():
        if name not in known:
            raise ParameterError(f"unknown parameter {name!r}; known: {', '.join(sorted(known))}")
        msg = known[name].check(value)
        if msg:
            raise ParameterError(msg)
        out[name] = int(value) if known[name].type == INTEGER else float(value)
    return out
