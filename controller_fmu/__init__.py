"""Force-tracking impedance controllers of the paper (pure Python cores, one module per law).

`LAWS` maps each controller name (the FMU's model name) to its core class; each law module
also exposes `NAME`, `PARAMETERS`, `VARIABLES` (inputs x, f, f_ref; output u; parameters) and
`validate(params)`. See docs/controllers.md.
"""
from .bcitsmc import BCITSMC
from .itsmc import ITSMC
from .pidc import PIDC
from .smcc import SMCC

LAWS = {"BCITSMC": BCITSMC, "ITSMC": ITSMC, "SMCC": SMCC, "PIDC": PIDC}

__all__ = ["LAWS", "BCITSMC", "ITSMC", "SMCC", "PIDC"]
