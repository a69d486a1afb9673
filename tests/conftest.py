"""Shared test helpers: paths of the built FMUs and a single-FMU stepping loop."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from usmforce.fmi.fmu import FmuInstance

# The tests run in the checkout (make test): its built FMUs, SSP folder and .ssp archive.
ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "fmus"
SSP_DIR = ROOT / "ssp"
SSP_ARCHIVE = SSP_DIR / "usmforce.ssp"
SCENARIO_DIR = ROOT / "scenarios"


def fmu_path(model: str) -> Path:
    path = FMU_DIR / f"{model}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} missing: run `usmforce build` (make test does)")
    return path


def run_fmu(model: str, params: dict, stop: float, h: float = 1e-3, inputs=None,
            outputs=("x", "f", "x_true", "v_true", "f_true"), name: str = "dut"):
    """Step one FMU from t = 0 to `stop` with communication step h; inputs: name -> f(t).

    Returns (t, Y) with Y[k] the outputs at t[k] = k h (row 0: after initialisation).
    """
    n = int(round(stop / h))
    inputs = inputs or {}
    with FmuInstance(fmu_path(model), name) as fmu:
        fmu.set(params)
        fmu.initialize(0.0)
        in_names = list(inputs)
        Y = np.empty((n + 1, len(outputs)))
        Y[0] = fmu.get(list(outputs))
        for k in range(n):
            t = k * h
            if in_names:
                fmu.set_inputs(in_names, [inputs[nm](t) for nm in in_names])
            fmu.do_step(t, h)
            Y[k + 1] = fmu.get(list(outputs))
    return np.arange(n + 1) * h, Y


def isclose(a, b, rel=0.0, abs=0.0):
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs)
