"""The same closed loop as the master, on the pure cores in one process (no FMUs).

Used as the independent second implementation the master is tested against (Gauss-Seidel and
Jacobi must agree with it to floating-point precision), as the FMI-overhead baseline of the
benchmark, and wherever many fast evaluations are needed (tuning). It mirrors the master's
semantics exactly: row k holds f_ref(t_k), the plant outputs at t_k and the command applied over
[t_k, t_k+1); the reference publishes value(t_k + h) after its step, as its FMU does.
"""
from __future__ import annotations

import numpy as np

from controller_fmu import LAWS
from plant_fmu.reference import ForceReference
from plant_fmu.stage import USMStage

COLUMNS = ["time", "reference.f_ref", "controller.u", "plant.x", "plant.f", "plant.x_true", "plant.v_true",
           "plant.f_true"]


def simulate_cores(controller: str, plant: dict | None = None, law: dict | None = None, reference: dict | None = None,
                   stop: float = 10.0, step: float = 1e-3, start: float = 0.0, mode: str = "gauss-seidel"):
    """(COLUMNS, data) of the closed loop; parameter dicts override the tables' defaults."""
    ref = ForceReference(reference or {})
    pl = USMStage(plant or {})
    ctrl = LAWS[controller](law or {})
    n = round((stop - start) / step)
    data = np.empty((n + 1, len(COLUMNS)))
    r = ref.value(start)
    u_prev = 0.0  # the controller FMU's initial output
    jacobi = mode == "jacobi"
    for k in range(n + 1):
        t = start + k * step
        if jacobi:
            u_applied = u_prev
        else:
            u_applied = ctrl.step(step, pl.x_meas, pl.f_meas, r)
        data[k] = (t, r, u_applied, pl.x_meas, pl.f_meas, pl.x_true, pl.v_true, pl.f_true)
        if k == n:
            break
        if jacobi:
            u_prev = ctrl.step(step, pl.x_meas, pl.f_meas, r)
        pl.step(t, step, u_applied)
        r = ref.value(t + step)
    return COLUMNS, data
