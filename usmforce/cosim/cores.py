"""The same closed loop as the master, on the pure cores in one process (no FMUs).

Used as the independent second implementation the master is tested against (Gauss-Seidel and
Jacobi must agree with it to floating-point precision), as the FMI-overhead baseline of the
benchmark, and wherever many fast evaluations are needed (tuning, the robustness suite). It
mirrors the master's semantics exactly: row k holds f_ref(t_k), the plant outputs at t_k and the
controller output at the exchange of t_k (Gauss-Seidel: u_k, applied over [t_k, t_k+1)); the
reference publishes value(t_k + h) after its step, as its FMU does. The master's timing options
are mirrored too (usmforce.cosim.master): `command_delay` samples of extra delay on u (a FIFO starting
at the controller's initial output 0 V), `zero_start` (the first exchange hands the controller
x = f = f_ref = 0; in Jacobi the plant's u is 0 then anyway) and `dropout_steps` (communication
points at which the controller reads x = f = 0).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from usmforce.errors import ParameterValueError
from usmforce.runtime.interface import ParameterError
from usmforce.controllers import LAWS
from usmforce.plant.reference import ForceReference
from usmforce.plant.stage import USMStage

COLUMNS = ["time", "reference.f_ref", "controller.u", "plant.x", "plant.f", "plant.x_true", "plant.v_true",
           "plant.f_true"]


def simulate_cores(controller: str, plant: dict | None = None, law: dict | None = None, reference: dict | None = None,
                   stop: float = 10.0, step: float = 1e-3, start: float = 0.0, mode: str = "gauss-seidel",
                   command_delay: int = 0, zero_start: bool = False, dropout_steps=()):
    """(COLUMNS, data) of the closed loop; parameter dicts override the tables' defaults."""
    try:
        ref = ForceReference(reference or {})
        pl = USMStage(plant or {})
        ctrl = LAWS[controller](law or {})
    except ParameterError as exc:  # the model refuses a value: a user error on the host side
        raise ParameterValueError(str(exc)) from None
    n = round((stop - start) / step)
    data = np.empty((n + 1, len(COLUMNS)))
    r = ref.value(start)
    u_prev = 0.0  # the controller FMU's initial output
    jacobi = mode == "jacobi"
    fifo = deque([0.0] * command_delay) if command_delay else None
    dropout = frozenset(dropout_steps)
    for k in range(n + 1):
        t = start + k * step
        x_in, f_in, r_in = pl.x_meas, pl.f_meas, r
        if k == 0 and zero_start:
            x_in = f_in = r_in = 0.0
        if k in dropout:
            x_in = f_in = 0.0
        if jacobi:
            u_out = u_prev
        else:
            u_out = ctrl.step(step, x_in, f_in, r_in)
        u_applied = u_out
        if fifo is not None:
            fifo.append(u_out)
            u_applied = fifo.popleft()
        data[k] = (t, r, u_out, pl.x_meas, pl.f_meas, pl.x_true, pl.v_true, pl.f_true)
        if k == n:
            break
        if jacobi:
            u_prev = ctrl.step(step, x_in, f_in, r_in)
        pl.step(t, step, u_applied)
        r = ref.value(t + step)
    return COLUMNS, data
