"""Thin pythonfmu slaves of the controllers, one class per registered law (no control logic here).

Every law in `controller_fmu.LAWS` gets a slave class of the same name with the common interface
(inputs x, f, f_ref; output u) and its module's parameter table. Adding a law to the registry is
all it takes to get its FMU (`usmforce build` builds one FMU per registered name).
"""
from __future__ import annotations

import importlib

from ..runtime.slave import TableSlave

from . import LAWS


class ControllerSlave(TableSlave):
    """Base of every controller FMU: u = law.step(h, x, f, f_ref) at each communication point."""

    FEEDTHROUGH = True  # u depends directly on x, f and f_ref
    INITIAL_FROM_PARAMETERS = False  # u holds its start value 0 V until the first step (publish)
    LAW = None

    def make_core(self, params):
        return self.LAW(params)

    def step(self, t, h):
        v = self._value
        v["u"] = self.core.step(h, v["x"], v["f"], v["f_ref"])

    def publish(self):
        pass  # u is written by step; before the first step it holds its start value 0 V


def _slave_class(name: str, law) -> type:
    module = importlib.import_module(law.__module__)
    doc = (module.__doc__ or name).strip().splitlines()[0]
    return type(name, (ControllerSlave,), {"VARIABLES": module.VARIABLES, "LAW": law,
                                           "DESCRIPTION": doc, "__doc__": doc, "__module__": __name__})


for _name, _law in LAWS.items():
    globals()[_name] = _slave_class(_name, _law)
