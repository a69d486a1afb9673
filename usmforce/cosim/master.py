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

The loop does no per-step work that can be done once: value references and ctypes value arrays
are preallocated, the fmi2SetReal/fmi2DoStep/fmi2GetReal functions are called directly, the
input wiring is a precomputed list of index copies, and rows go into a preallocated array.
Every FMU instance is freed, also on error; on error the rows computed so far are kept in the
raised `SimulationError`.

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
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usmforce.fmi.fmu import FmuError, FmuInstance
from fmpy.fmi2 import fmi2Real

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"


class SimulationError(RuntimeError):
    """A run failed; `result` holds the rows computed before the failure."""

    def __init__(self, message: str, result: "Result"):
        super().__init__(message)
        self.result = result


@dataclass
class Result:
    names: list                   # column names: "time", then "<component>.<variable>"
    data: np.ndarray              # rows x columns, float64
    meta: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no recorded column {name!r}; recorded: {', '.join(self.names)}") from None

    @property
    def time(self) -> np.ndarray:
        return self.data[:, 0]

    def structured(self) -> np.ndarray:
        """As a numpy structured array (the form fmpy.util.write_csv and plot functions take)."""
        out = np.empty(len(self.data), dtype=[(n, np.float64) for n in self.names])
        for i, n in enumerate(self.names):
            out[n] = self.data[:, i]
        return out


@dataclass
class ComponentSpec:
    """What the master needs of one component: its FMU, its start values and its wiring."""
    name: str
    fmu: Path
    parameters: dict
    outputs: list                 # output variable names to read every step
    inputs: list                  # (input name, source component, source output)


class _Unit:
    """One running FMU with its preallocated exchange buffers."""

    def __init__(self, spec: ComponentSpec, inst: FmuInstance):
        self.spec, self.inst = spec, inst
        self.c, self.do_step, self.set_real, self.get_real = inst.step_functions()
        self.out_names = list(spec.outputs)
        self.out_vr = inst.real_refs(self.out_names)
        self.out = (fmi2Real * len(self.out_names))()
        self.n_out = len(self.out_names)
        self.in_names = [i[0] for i in spec.inputs]
        self.in_vr = inst.real_refs(self.in_names)
        self.inp = (fmi2Real * len(self.in_names))()
        self.n_in = len(self.in_names)
        self.feedthrough = _has_feedthrough(inst) if self.n_in else False
        self.copies = []          # (input index, source unit, source output index), filled by the master


def _has_feedthrough(inst: FmuInstance) -> bool:
    """True if any output depends directly on an input (FMI 2.0: no `dependencies` = depends on all)."""
    outputs = inst.md.outputs
    if not outputs:
        return False
    inputs = {v for v in inst.md.modelVariables if v.causality == "input"}
    for unknown in outputs:
        deps = unknown.dependencies
        if deps is None or any(d in inputs for d in deps):
            return True
    return False


def step_count(start: float, stop: float, step: float, minimum: int = 0) -> int:
    """The number N of communication steps from start to stop (t_k = start + k step, k = 0 .. N);
    ValueError unless stop - start is a whole number (>= minimum) of steps."""
    n = round((stop - start) / step)
    if n < minimum or abs(n * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
        kind = "positive" if minimum > 0 else "non-negative"
        raise ValueError(f"stop - start = {stop - start!r} s is not a {kind} whole number of steps of {step!r} s")
    return n


def simulate(components: list, stop: float, step: float = 1e-3, start: float = 0.0, mode: str = GAUSS_SEIDEL,
             record: list | None = None, progress=None, delays: dict | None = None, zero_start: bool = False,
             zero_inputs: dict | None = None) -> Result:
    """Run the system from `start` to `stop` with communication step `step`.

    components: list of ComponentSpec; record: "<component>.<output>" names (default: every output
    read by the master). Returns a Result with rows at t_k = start + k step, k = 0 .. N.
    delays ("<component>.<input>" -> whole steps >= 0), zero_start and zero_inputs (step index
    k -> "<component>.<input>" names): see the module docstring.
    """
    if mode not in (GAUSS_SEIDEL, JACOBI):
        raise ValueError(f"mode = {mode!r}: use {GAUSS_SEIDEL!r} or {JACOBI!r}")
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"step = {step!r} s must be a positive finite number")
    n_steps = step_count(start, stop, step)
    delays, zero_inputs = dict(delays or {}), dict(zero_inputs or {})
    for name, d in delays.items():
        if isinstance(d, bool) or not isinstance(d, int) or d < 0:
            raise ValueError(f"delay of {name!r}: {d!r} must be a whole number of steps >= 0")
    for k in zero_inputs:
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= n_steps:
            raise ValueError(f"zero_inputs: step {k!r} is not a communication point 0 .. {n_steps}")
    units: list[_Unit] = []
    names, data, k = ["time"], np.empty((0, 1)), 0
    try:
        for spec in components:
            inst = FmuInstance(spec.fmu, spec.name)
            try:
                inst.set(spec.parameters)
                unit = _Unit(spec, inst)
            except BaseException:
                inst.free()
                raise
            units.append(unit)
        by_name = {u.spec.name: u for u in units}
        for u in units:
            for i, (inp, src, out) in enumerate(u.spec.inputs):
                if src not in by_name:
                    raise FmuError(f"{u.spec.name}.{inp} is wired to the missing component {src!r}")
                s = by_name[src]
                if out not in s.out_names:
                    raise FmuError(f"{u.spec.name}.{inp} is wired to {src}.{out}, which is not an output read by the master")
                u.copies.append((i, s, s.out_names.index(out)))
        inputs_of = {f"{u.spec.name}.{inp}": (u, i) for u in units for i, inp in enumerate(u.in_names)}
        for name in list(delays) + [n for names_k in zero_inputs.values() for n in names_k]:
            if name not in inputs_of:
                raise FmuError(f"no wired input {name!r}; wired inputs: {', '.join(inputs_of) or 'none'}")
        zero_at = {}   # k -> {unit: [input indices]}
        for k, names_k in zero_inputs.items():
            for name in names_k:
                u, i = inputs_of[name]
                zero_at.setdefault(k, {}).setdefault(u, []).append(i)
        # record columns: (unit, output index)
        cols = []
        wanted = record or [f"{u.spec.name}.{n}" for u in units for n in u.out_names]
        for w in wanted:
            comp, _, var = w.partition(".")
            if comp not in by_name or var not in by_name[comp].out_names:
                raise FmuError(f"cannot record {w!r}: no such component output")
            cols.append((by_name[comp], by_name[comp].out_names.index(var)))
        names = ["time"] + list(wanted)
        data = np.full((n_steps + 1, len(names)), np.nan)

        for u in units:
            u.inst.initialize(start, stop)
        for u in units:
            _read(u, start)
        fifos = {}     # unit -> [(input index, FIFO)], the FIFO full of the source's initial value
        for name, d in delays.items():
            u, i = inputs_of[name]
            if d:
                _, s, j = u.copies[i]
                fifos.setdefault(u, []).append((i, deque([s.out[j]] * d)))
        first = _feedthrough_order(units) if mode == GAUSS_SEIDEL else []
        rest = [u for u in units if u not in first]
        col_src = [(u.out, j) for u, j in cols]
        report_every = max(1, n_steps // 100)
        isfinite = math.isfinite

        def plan(u):
            # everything the loop touches, bound once: no attribute lookups per step
            return (u, u.c, u.do_step, u.set_real, u.get_real, u.in_vr, u.n_in, u.inp,
                    [(i, s.out, j) for i, s, j in u.copies], u.out_vr, u.n_out, u.out, u.feedthrough)

        stepped = set()   # units that have stepped at the current point (zero_start, first point only)

        def set_inputs(p, t, k):
            u, c, _, set_real, _, in_vr, n_in, inp, copies = p[:9]
            if n_in:
                for i, src, j in copies:
                    inp[i] = src[j]
                if k == 0 and zero_start:
                    for i, s, _ in u.copies:
                        if s not in stepped:
                            inp[i] = 0.0
                zero = zero_at.get(k)
                if zero is not None and u in zero:
                    for i in zero[u]:
                        inp[i] = 0.0
                fifo = fifos.get(u)
                if fifo is not None:
                    for i, q in fifo:
                        q.append(inp[i])
                        inp[i] = q.popleft()
                status = set_real(c, in_vr, n_in, inp)
                if status > 1:
                    raise u.inst.step_failed(status, t, "fmi2SetReal")

        def advance(p, t, t_out):
            u, c, do_step, _, get_real, _, _, _, _, out_vr, n_out, out, _ = p
            status = do_step(c, t, step, 1)
            if status > 1:
                raise u.inst.step_failed(status, t)
            if n_out:
                status = get_real(c, out_vr, n_out, out)
                if status > 1:
                    raise u.inst.step_failed(status, t_out, f"fmi2GetReal({', '.join(u.out_names)})")
                if not isfinite(sum(out)):
                    _read(u, t_out)  # raises the message naming the variable

        first_p, rest_p, all_p = [plan(u) for u in first], [plan(u) for u in rest], [plan(u) for u in units]
        for k in range(n_steps + 1):
            t = start + k * step
            t_next = start + (k + 1) * step
            if mode == GAUSS_SEIDEL:
                # a feedthrough unit's output (the controller's u_k) belongs to row k, t_k
                for p in first_p:
                    set_inputs(p, t, k)
                    advance(p, t, t)
                    if k == 0:
                        stepped.add(p[0])
            else:
                for p in all_p:
                    set_inputs(p, t, k)
            row = data[k]
            row[0] = t
            for c, (buf, j) in enumerate(col_src, 1):
                row[c] = buf[j]
            if k == n_steps:
                break
            for p in (rest_p if mode == GAUSS_SEIDEL else all_p):
                if mode == GAUSS_SEIDEL:
                    set_inputs(p, t, k)
                advance(p, t, t if (p[12] and mode == GAUSS_SEIDEL) else t_next)
            if progress is not None and k % report_every == 0:
                progress(k, n_steps)
        meta = {"mode": mode, "step": step, "start": start, "stop": stop}
        if delays or zero_start or zero_inputs:
            meta.update(delays=delays, zero_start=zero_start, zero_inputs={k: list(v) for k, v in zero_inputs.items()})
        return Result(names, data, meta)
    except (FmuError, _Fault) as exc:
        rows = data[:k] if len(data) else data
        raise SimulationError(str(exc), Result(names, rows, {"mode": mode, "step": step, "failed_at_row": k})) from None
    finally:
        for u in units:
            u.inst.free()


class _Fault(RuntimeError):
    pass


def _feedthrough_order(units):
    """Feedthrough units, each after the feedthrough units it reads from (an algebraic loop is an error)."""
    ft = [u for u in units if u.feedthrough]
    order = []
    while ft:
        ready = [u for u in ft if all(s not in ft or s is u for _, s, _ in u.copies)]
        if not ready:
            raise FmuError("algebraic loop between FMUs with direct feedthrough: "
                           + ", ".join(u.spec.name for u in ft))
        for u in ready:
            order.append(u)
            ft.remove(u)
    return order


def _read(u: _Unit, t: float) -> None:
    if u.n_out:
        status = u.get_real(u.c, u.out_vr, u.n_out, u.out)
        if status > 1:
            raise u.inst.step_failed(status, t, f"fmi2GetReal({', '.join(u.out_names)})")
        if not math.isfinite(sum(u.out)):
            bad = [n for n, v in zip(u.out_names, u.out) if not math.isfinite(v)]
            raise _Fault(f"FMU {u.spec.name!r} ({Path(u.spec.fmu).name}) produced a non-finite "
                         f"{', '.join(f'{n} = {v!r}' for n, v in zip(u.out_names, u.out) if n in bad)} at t = {t:.6g} s")


