"""The co-simulation master: fixed communication step, Gauss-Seidel (default) or Jacobi.

Time comes from an integer counter, t_k = t0 + k h. Every recorded row k is stamped t_k and holds
the values that belong to t_k: the outputs of the plant and the reference at t_k and the
controller command applied over [t_k, t_k+1).

Gauss-Seidel (default), the sampled-data loop of the dSPACE board with zero-order hold: at t_k
the FMUs whose outputs depend directly on their inputs (the controller: feedthrough declared in
its modelDescription) read the current outputs of the others (reference f_ref(t_k), plant
x(t_k), f(t_k)) and step first; then the others step, reading the fresh values (the plant gets
u_k). So the order is reference (its value at t_k), controller, plant.

Jacobi: every FMU steps on the values exchanged at the last communication point, as libcosim's
fixed-step algorithm does. The controller still sees x(t_k), f(t_k), f_ref(t_k), but the plant
gets the controller output available at t_k, which is u_{k-1}: one communication step of delay
on the command (u_{-1} is the controller's initial output, 0 V).

The parts, kept apart as libcosim keeps them: the algorithm (usmforce.cosim.schedule: the
order and the input wiring, decided once before the first step), the execution
(usmforce.cosim.stepping: the loop over the communication points) and the observers
(usmforce.cosim.observers: the recorder and the progress callback). This module sets the run up
(instances, start values, wiring, initialisation), hands it to the loop and frees every FMU
instance, also on error; on error the rows computed so far are kept in the raised
`SimulationError`. Per step the loop makes the FMI calls through function pointers bound once
to exact ctypes arguments (usmforce.fmi.fmu.StepCalls) and tests no mode or option. The same
schedule also runs in C (usmforce.cosim.native_loop, `loop="compiled"`; by default whenever its
library is built and the calls are plain C functions), with the same rows bit for bit and the same
errors; the Python loop stays the reference (`loop="python"`, or USMFORCE_LOOP=python).

Timing options (what other hosts do, reproducible here; docs/robustness.md):
- `delays = {"plant.u": d}`: the input receives its source's value d communication steps late
  (a FIFO on the connection). The FIFO starts full of the source's value after initialisation
  (the controller's initial output, 0 V), as the Jacobi exchange does for its one step, so
  Gauss-Seidel with d = 1 is exactly Jacobi, and Jacobi with d = 1 is Gauss-Seidel with d = 2.
- `zero_start = True`: at the first communication point every input whose source has not yet
  stepped reads 0 instead of the source's output (a host that starts every connection at 0
  before the first exchange). In Gauss-Seidel that is the controller's x, f, f_ref (the plant
  gets the u the controller computed from them); in Jacobi every input.
- `zero_inputs = {k: ["controller.x", "controller.f"]}`: at communication point k those inputs
  read 0 for one step (a lost sensor sample read as zero).
A zeroed value enters a delayed connection's FIFO like any exchanged value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2Real

from usmforce.errors import EXIT_FAILED, SettingError, UsmforceError
from usmforce.fmi.fmu import FmuError, FmuInstance, kept, release
from usmforce.cosim.observers import Progress, Recorder
from usmforce.cosim.schedule import GAUSS_SEIDEL, JACOBI, Unit, add_delays, build_schedule, fill_fifos, \
    has_feedthrough, read_outputs, wire
from usmforce.cosim.stepping import StepFailure, Stopped, run
from usmforce.cosim import native_loop

__all__ = ["GAUSS_SEIDEL", "JACOBI", "ComponentSpec", "Result", "SimulationError", "column_index", "simulate",
           "step_count"]


class SimulationError(UsmforceError, RuntimeError):
    """A run failed while simulating (exit 3, docs/errors.md); `result` holds the rows computed before the failure."""

    exit_code = EXIT_FAILED

    def __init__(self, message: str, result: "Result"):
        super().__init__(message)
        self.result = result


@dataclass
class Result:
    names: list                   # column names: "time", then "<component>.<variable>"
    data: np.ndarray              # rows x columns, float64
    meta: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        """A column by name ("MyStage.f"), or by role ("plant.f": the component meta["roles"] names)."""
        return self.data[:, column_index(self.names, self.meta.get("roles", {}), name)]

    @property
    def time(self) -> np.ndarray:
        return self.data[:, 0]


def column_index(names: list, roles: dict, name: str) -> int:
    """The index of column `name` in `names`: as recorded, else a role's ("plant.f" -> roles["plant"] + ".f")."""
    if name in names:
        return names.index(name)
    comp, dot, var = name.partition(".")
    if dot and f"{roles.get(comp)}.{var}" in names:
        return names.index(f"{roles[comp]}.{var}")
    raise KeyError(f"no recorded column {name!r}; recorded: {', '.join(names)}")


@dataclass
class ComponentSpec:
    """What the master needs of one component: its FMU, its start values and its wiring."""
    name: str
    fmu: Path
    parameters: dict
    outputs: list                 # output variable names to read every step
    inputs: list                  # (input name, source component, source output)
    ports: dict = field(default_factory=dict)   # interface name -> the FMU's own (a controller from elsewhere)
    scales: dict = field(default_factory=dict)  # interface name -> SI value of the FMU's unit of it (mm: 0.001)


def step_count(start: float, stop: float, step: float, minimum: int = 0) -> int:
    """The number N of communication steps from start to stop (t_k = start + k step, k = 0 .. N);
    SettingError unless stop - start is a whole number (>= minimum) of steps."""
    n = round((stop - start) / step)
    if n < minimum or abs(n * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
        kind = "positive" if minimum > 0 else "non-negative"
        raise SettingError(f"stop - start = {stop - start!r} s is not a {kind} whole number of steps of {step!r} s")
    return n


def _check_options(n_steps, delays, zero_inputs) -> None:
    for name, d in delays.items():
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise SettingError(f"delay of {name!r}: {d!r} must be a whole number of steps >= 0")
    for k in zero_inputs:
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= n_steps:
            raise SettingError(f"zero_inputs: step {k!r} is not a communication point 0 .. {n_steps}")


def _instantiate(spec: ComponentSpec, clock, step: float) -> Unit:
    inst = kept(spec.fmu, spec.name, spec.ports, spec.scales) or \
        FmuInstance(spec.fmu, spec.name, ports=spec.ports, scales=spec.scales)
    try:
        inst.set(spec.parameters)
        calls = inst.lean_calls([i[0] for i in spec.inputs], spec.outputs, clock, step)
        return Unit(spec, inst, calls, has_feedthrough(inst) if spec.inputs else False)
    except BaseException:
        inst.free()
        raise


def _timing_options(units: list, delays: dict, zero_inputs: dict) -> dict:
    """Check the named inputs, give the delayed ones their FIFOs; returns k -> {unit: [input indices]}."""
    inputs_of = {f"{u.name}.{inp}": (u, i) for u in units for i, inp in enumerate(u.calls.inputs)}
    for name in list(delays) + [n for names_k in zero_inputs.values() for n in names_k]:
        if name not in inputs_of:
            raise FmuError(f"no wired input {name!r}; wired inputs: {', '.join(inputs_of) or 'none'}")
    add_delays(delays, inputs_of)
    zero_at = {}
    for k, names_k in zero_inputs.items():
        for name in names_k:
            u, i = inputs_of[name]
            zero_at.setdefault(k, {}).setdefault(u, []).append(i)
    return zero_at


def simulate(components: list, stop: float, step: float = 1e-3, start: float = 0.0, mode: str = GAUSS_SEIDEL,
             record: list | None = None, progress=None, delays: dict | None = None, zero_start: bool = False,
             zero_inputs: dict | None = None, loop: str | None = None) -> Result:
    """Run the system from `start` to `stop` with communication step `step`.

    components: list of ComponentSpec; record: "<component>.<output>" names (default: every output
    read by the master). Returns a Result with rows at t_k = start + k step, k = 0 .. N.
    delays ("<component>.<input>" -> whole steps >= 0), zero_start and zero_inputs (step index
    k -> "<component>.<input>" names): see the module docstring. loop: "auto" (default, or
    $USMFORCE_LOOP), "python" or "compiled" (usmforce.cosim.native_loop; the same rows). progress: a callback
    (k, N) after every hundredth step k; when it returns False the run stops there: the Result holds rows 0 .. k
    and meta["stopped_at"] = t_k (the FMUs freed as after a complete run).
    """
    if mode not in (GAUSS_SEIDEL, JACOBI):
        raise SettingError(f"mode = {mode!r}: use {GAUSS_SEIDEL!r} or {JACOBI!r}")
    if not (step > 0 and math.isfinite(step)):
        raise SettingError(f"step = {step!r} s must be a positive finite number")
    n_steps = step_count(start, stop, step)
    delays, zero_inputs = dict(delays or {}), dict(zero_inputs or {})
    _check_options(n_steps, delays, zero_inputs)
    loop = native_loop.resolve(loop)
    lib = native_loop.library(build=loop == "compiled") if loop != "python" else None
    clock = fmi2Real(start)      # the communication point every bound fmi2DoStep starts from
    units: list[Unit] = []
    recorder, completed = None, False
    try:
        for spec in components:
            units.append(_instantiate(spec, clock, step))
        wire(units)
        zero_at = _timing_options(units, delays, zero_inputs)
        recorder = Recorder(units, record, n_steps)
        schedule = build_schedule(units, mode, zero_start, zero_at)
        for u in units:
            u.inst.initialize(start, stop)
        for u in units:
            read_outputs(u, start)
        fill_fifos(units)
        observer = Progress(progress, n_steps) if progress is not None else None
        compiled = native_loop.compiled_loop(loop, lib, units, schedule, recorder, clock, start, step)
        rows = n_steps + 1
        try:
            if compiled is None:
                run(schedule, clock, start, step, n_steps, recorder, observer)
            else:
                compiled.run(n_steps, observer)
        except Stopped as stop_at:   # the progress callback returned False: the rows so far
            rows = stop_at.step
        completed = True
        meta = {"mode": mode, "step": step, "start": start, "stop": stop}
        if rows <= n_steps:
            meta["stopped_at"] = start + (rows - 1) * step
        if delays or zero_start or zero_inputs:
            meta.update(delays=delays, zero_start=zero_start, zero_inputs={k: list(v) for k, v in zero_inputs.items()})
        return Result(recorder.names, recorder.data if rows > n_steps else recorder.rows(rows).copy(), meta)
    except FmuError as exc:
        failed_at = exc.step if isinstance(exc, StepFailure) else 0   # rows 0 .. failed_at-1 are complete
        names, rows = (recorder.names, recorder.rows(failed_at)) if recorder else (["time"], np.empty((0, 1)))
        raise SimulationError(str(exc), Result(names, rows, {"mode": mode, "step": step, "failed_at_row": failed_at})) from None
    finally:
        for u in units:   # (in a batch's worker a completed run's instances are kept for its next run: release)
            release(u.inst, completed)
