"""The master algorithm, decided once before the first step: which FMU steps when, and what each
input reads.

A `Unit` is one running FMU with its bound per-step calls (usmforce.fmi.fmu.StepCalls) and its
input wiring. `build_schedule` turns the units, the order (Gauss-Seidel or Jacobi) and the timing
options into a `Schedule`: for one communication step, the list of actions before the row is
recorded (`before`) and after it (`after`); the loop (usmforce.cosim.stepping) calls them as
`action(t, t_out)`, t the communication point the step starts from and t_out the time the outputs
read in that phase belong to (t before the record, t_next after it).

Gauss-Seidel: before = each feedthrough unit's inputs then its step (in dependency order), after =
the other units in component order, each its inputs then its step. Jacobi: before = every unit's
inputs (all from the values of the last exchange), after = every unit's step. An action is
"set inputs" (copy the wired outputs into the input array, apply the timing options, fmi2SetReal)
or "advance" (fmi2DoStep, fmi2GetReal, finiteness check); each is a closure specialised at set-up,
so the loop tests no mode or option. Steps where an input reads 0 (zero_start at k = 0, the
zero_inputs samples) get their own action lists in `Schedule.special`. The same lists as data
(`Op`: SET or ADVANCE of one unit, with the inputs it reads as 0) are `Schedule.ops` and
`Schedule.special_ops`: what the compiled loop (usmforce.cosim.native_loop) runs.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from usmforce.errors import SettingError
from usmforce.fmi.fmu import FmuError, FmuInstance

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"


class NonFiniteOutput(FmuError):
    """An FMU returned a NaN or an infinity (the message names the variables and the time)."""


@dataclass(eq=False)
class Copy:
    """Input `index` of a unit reads output `out_index` of unit `source`."""
    index: int
    source: "Unit"
    out_index: int


@dataclass(eq=False)
class Unit:
    """One running FMU: its spec (a usmforce.cosim.master.ComponentSpec), instance, bound calls."""
    spec: object
    inst: FmuInstance
    calls: object                                  # usmforce.fmi.fmu.StepCalls
    feedthrough: bool                              # an output depends directly on an input
    copies: list = field(default_factory=list)     # Copy per input, in input order
    fifos: list = field(default_factory=list)      # (input index, FIFO deque, delay) of delayed inputs

    @property
    def name(self) -> str:
        return self.spec.name


def has_feedthrough(inst: FmuInstance) -> bool:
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


def wire(units: list) -> None:
    """Fill every unit's `copies` from its spec's (input, source component, source output)."""
    by_name = {u.name: u for u in units}
    for u in units:
        for i, (inp, src, out) in enumerate(u.spec.inputs):
            if src not in by_name:
                raise FmuError(f"{u.name}.{inp} is wired to the missing component {src!r}")
            s = by_name[src]
            if out not in s.calls.outputs:
                raise FmuError(f"{u.name}.{inp} is wired to {src}.{out}, which is not an output read by the master")
            u.copies.append(Copy(i, s, s.calls.outputs.index(out)))


def feedthrough_order(units: list) -> list:
    """Feedthrough units, each after the feedthrough units it reads from (an algebraic loop is an error)."""
    ft = [u for u in units if u.feedthrough]
    order = []
    while ft:
        ready = [u for u in ft if all(c.source not in ft or c.source is u for c in u.copies)]
        if not ready:
            raise FmuError("algebraic loop between FMUs with direct feedthrough: " + ", ".join(u.name for u in ft))
        for u in ready:
            order.append(u)
            ft.remove(u)
    return order


def read_outputs(u: Unit, t: float) -> None:
    """fmi2GetReal of the unit's outputs into its output array, checked (status and finiteness)."""
    calls = u.calls
    if calls.get_outputs is None:
        return
    status = calls.get_outputs()
    if status > 1:
        raise u.inst.step_failed(status, t, f"{u.inst.calls['get_real']}({', '.join(calls.outputs)})")
    check_finite(u, t)


def check_finite(u: Unit, t: float) -> None:
    """Raise NonFiniteOutput naming every non-finite output of the unit (read at time t)."""
    bad = [(n, v) for n, v in zip(u.calls.outputs, u.calls.out_view) if not math.isfinite(v)]
    if bad:
        raise NonFiniteOutput(f"FMU {u.name!r} ({Path(u.spec.fmu).name}) produced a non-finite "
                              f"{', '.join(f'{n} = {v!r}' for n, v in bad)} at t = {t:.6g} s")


def add_delays(delays: dict, inputs_of: dict) -> None:
    """An (empty) FIFO per input with a delay of d >= 1 steps; `fill_fifos` fills them."""
    for name, d in delays.items():
        u, i = inputs_of[name]
        if d:
            u.fifos.append((i, deque(), d))


def fill_fifos(units: list) -> None:
    """Each FIFO full of its source's value after initialisation (call after read_outputs)."""
    for u in units:
        for i, q, d in u.fifos:
            c = u.copies[i]
            q.extend([c.source.calls.out_view[c.out_index]] * d)


# ---- the actions of one step ------------------------------------------------------------------
def set_action(u: Unit, zeros: tuple = ()):
    """Copy the wired outputs into u's inputs, zero `zeros`, pass the delayed ones through their
    FIFOs (a zeroed value enters the FIFO like any exchanged value), then fmi2SetReal."""
    calls, failed, set_call = u.calls, u.inst.step_failed, u.inst.calls["set_real"]
    inp, set_inputs = calls.inp_view, calls.set_inputs
    copies = tuple((c.index, c.source.calls.out_view, c.out_index) for c in u.copies)
    fifos = tuple((i, q) for i, q, _ in u.fifos)
    if not zeros and not fifos:
        def act(t, t_out):
            for i, src, j in copies:
                inp[i] = src[j]
            status = set_inputs()
            if status > 1:
                raise failed(status, t, set_call)
    else:
        def act(t, t_out):
            for i, src, j in copies:
                inp[i] = src[j]
            for i in zeros:
                inp[i] = 0.0
            for i, q in fifos:
                q.append(inp[i])
                inp[i] = q.popleft()
            status = set_inputs()
            if status > 1:
                raise failed(status, t, set_call)
    return act


def advance_action(u: Unit):
    """fmi2DoStep from t (the shared clock), then fmi2GetReal of the outputs, which belong to t_out."""
    calls, failed = u.calls, u.inst.step_failed
    do_step, get_outputs, out = calls.do_step, calls.get_outputs, calls.out_view
    get_call = f"{u.inst.calls['get_real']}({', '.join(calls.outputs)})"
    isfinite = math.isfinite
    if get_outputs is None:
        def act(t, t_out):
            status = do_step()
            if status > 1:
                raise failed(status, t)
    else:
        def act(t, t_out):
            status = do_step()
            if status > 1:
                raise failed(status, t)
            status = get_outputs()
            if status > 1:
                raise failed(status, t_out, get_call)
            if not isfinite(sum(out)):
                check_finite(u, t_out)
    return act


@dataclass(frozen=True, eq=False)
class Op:
    """One action as data (what a compiled loop runs): kind SET (unit u reads its inputs, `zeros`
    read as 0, the delayed ones through their FIFOs, then fmi2SetReal) or ADVANCE (fmi2DoStep,
    fmi2GetReal, finiteness check)."""
    kind: str
    unit: Unit
    zeros: tuple = ()


SET, ADVANCE = "set", "advance"


@dataclass
class Schedule:
    """The actions of one communication step; `special` k -> (before, after) for steps where inputs
    read 0. `ops` is the same as data: (before, after) Op lists, `special_ops` k -> (before, after)."""
    mode: str
    before: list
    after: list
    special: dict
    ops: tuple = ((), ())
    special_ops: dict = field(default_factory=dict)


def build_schedule(units: list, mode: str, zero_start: bool = False, zero_at: dict | None = None) -> Schedule:
    """zero_at: step k -> {unit: [input indices]} read as 0 at k; zero_start: at k = 0 every input
    whose source has not stepped yet at that point reads 0."""
    if mode not in (GAUSS_SEIDEL, JACOBI):
        raise SettingError(f"mode = {mode!r}: use {GAUSS_SEIDEL!r} or {JACOBI!r}")
    first = feedthrough_order(units) if mode == GAUSS_SEIDEL else []
    rest = [u for u in units if u not in first]
    with_inputs = [u for u in units if u.copies]

    def lists(zeros: dict):
        def setter(u):
            return Op(SET, u, tuple(sorted(set(zeros.get(u, ())))))

        def exchange(u):   # Gauss-Seidel: a unit reads its inputs, then steps
            return ([setter(u)] if u.copies else []) + [Op(ADVANCE, u)]
        if mode == GAUSS_SEIDEL:
            before = [a for u in first for a in exchange(u)]
            after = [a for u in rest for a in exchange(u)]
        else:
            before = [setter(u) for u in with_inputs]
            after = [Op(ADVANCE, u) for u in units]
        return before, after

    zeros_at = {k: {u: list(i) for u, i in z.items()} for k, z in (zero_at or {}).items()}
    if zero_start:
        stepped = set()   # in Gauss-Seidel the feedthrough units before u have stepped when u reads
        z0 = zeros_at.setdefault(0, {})
        for u in first:
            z0.setdefault(u, []).extend(c.index for c in u.copies if c.source not in stepped)
            stepped.add(u)
        for u in rest:
            z0.setdefault(u, []).extend(c.index for c in u.copies if c.source not in stepped)
    before, after = lists({})
    special_ops = {k: lists(z) for k, z in sorted(zeros_at.items())}
    special = {k: (actions(b), actions(a)) for k, (b, a) in special_ops.items()}
    return Schedule(mode, actions(before), actions(after), special, (before, after), special_ops)


def actions(ops: list) -> list:
    """The closures of an Op list (set_action / advance_action)."""
    return [set_action(op.unit, op.zeros) if op.kind == SET else advance_action(op.unit) for op in ops]
