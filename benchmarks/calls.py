"""The master's call path measured side by side: `python -m benchmarks.calls [--rounds N]
[--before COMMIT]` (docs/performance.md, "The lean call path").

Scenario: the 10 s Table II loop (scenarios/paper/base.toml: BCITSMC, 0.5 Hz S-curve, Gauss-Seidel;
the same components as benchmarks), the built pythonfmu FMUs and SSP. Each round runs, in turn:
- before: usmforce/cosim/master.py as of COMMIT (read with `git show`, so only in a checkout;
  skipped without git), the master before the lean call path;
- master: usmforce.cosim.master.simulate as it is now, its Python loop (loop="python");
- floor: a hand-written loop of the same eight FMI calls per step through the same bound calls
  (usmforce.fmi.fmu.StepCalls), no recording, no finiteness checks, no schedule: what the FMU
  calls themselves cost from Python.
Then one FMI call alone (`calls`): fmi2GetReal of one value and fmi2DoStep of the reference
FMU (each step from the communication point the last one reached, every status checked: the FMUs
refuse a step that does not continue the last one, so repeating t = 0 would time the refusal), through FMPy's function with argtypes as the master before called it (component as int,
step and time as Python floats) and through the bare bound call of StepCalls, alternating.
On a shared machine only ratios inside a round are worth much; the table gives each route's
best and median wall time, the real-time factor of the best, and the ratios before / master and
master / floor per round (min, median, max over the rounds).

The helpers `flavour_specs`, `alternate`, `spread`, `calls_per_step` and `bare_call_costs` also
serve `usmforce bench`'s side-by-side routes of both flavours (benchmarks, `routes`).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

from fmpy.fmi2 import fmi2Real

from usmforce import paths
from usmforce.fmi.fmu import FmuInstance
from usmforce.plant.reference import SHAPES
from usmforce.ssp.read import SspFolder
from usmforce.cosim.master import simulate
from usmforce.cosim.system import component_specs

STOP = 10.0
BEFORE = "ddf18b3"   # the master before the restructuring and the lean call path


#: scenarios/paper/base.toml on the built SSP: variant BCITSMC, its bindings (membrane_1layer),
#: the paper's reference (the experiments layer is above this one, so its values are written here)
PAPER_REFERENCE = {"shape": SHAPES["scurve"], "frequency": 0.5, "amplitude": 0.1, "preload": 0.05}


def table_ii_specs():
    return flavour_specs("python")


def master_at(commit: str):
    """usmforce/cosim/master.py of `commit` as a module, or None (not a checkout, no git, no such commit)."""
    if paths.CHECKOUT is None:
        return None
    try:
        src = subprocess.run(["git", "-C", str(paths.CHECKOUT), "show", f"{commit}:usmforce/cosim/master.py"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    module = types.ModuleType(f"usmforce_master_{commit}")
    sys.modules[module.__name__] = module   # dataclasses look their module up there
    exec(compile(src, f"{commit}:usmforce/cosim/master.py", "exec"), module.__dict__)
    return module


def floor_loop(specs, stop: float, step: float = 1e-3) -> None:
    """The eight FMI calls per step of the Gauss-Seidel Table II loop, nothing else."""
    clock = fmi2Real(0.0)
    insts, calls = {}, {}
    try:
        for s in specs:
            insts[s.name] = inst = FmuInstance(s.fmu, s.name)
            inst.set(s.parameters)
            calls[s.name] = inst.lean_calls([i[0] for i in s.inputs], s.outputs, clock, step)
        for inst in insts.values():
            inst.initialize(0.0, stop)
        ref, ctl, plant = calls["reference"], calls["controller"], calls["plant"]
        wiring = {s.name: s.inputs for s in specs}
        assert [i[1:] for i in wiring["controller"]] == [("reference", "f_ref"), ("plant", "x"), ("plant", "f")]
        assert plant.outputs[:2] == ["x", "f"] and wiring["plant"] == [("u", "controller", "u")]
        r_do, r_get, r_out = ref.do_step, ref.get_outputs, ref.out_view
        c_set, c_do, c_get, c_in, c_out = ctl.set_inputs, ctl.do_step, ctl.get_outputs, ctl.inp_view, ctl.out_view
        p_set, p_do, p_get, p_in, p_out = plant.set_inputs, plant.do_step, plant.get_outputs, plant.inp_view, plant.out_view
        r_get()
        p_get()
        for k in range(round(stop / step)):
            clock.value = k * step
            c_in[0], c_in[1], c_in[2] = r_out[0], p_out[0], p_out[1]
            c_set()
            c_do()
            c_get()
            p_in[0] = c_out[0]
            r_do()
            r_get()
            p_set()
            p_do()
            p_get()
    finally:
        for inst in insts.values():
            inst.free()


def table_ii_system(flavour: str = "python") -> Path:
    """The SSP folder of a flavour: ./ssp (pythonfmu FMUs) or ./ssp/native (native C FMUs)."""
    return paths.ssp_dir() / "native" if flavour == "native" else paths.ssp_dir()


def flavour_specs(flavour: str = "python"):
    """table_ii_specs() on the FMUs of a flavour."""
    with SspFolder(table_ii_system(flavour)) as folder:
        return component_specs(folder.ssd("BCITSMC"), {"reference": PAPER_REFERENCE})


def alternate(routes: dict, rounds: int, echo=print) -> dict:
    """Wall times [s] of each route, the routes run in turn in every round (side by side)."""
    times = {name: [] for name in routes}
    for r in range(rounds):
        for name, run in routes.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
        echo(f"round {r + 1}/{rounds}: " + ", ".join(f"{n} {v[-1] * 1e3:.1f} ms" for n, v in times.items()))
    return times


def spread(values) -> tuple:
    """(min, median, max)."""
    return min(values), statistics.median(values), max(values)


def calls_per_step(specs) -> int:
    """FMI calls per communication step of the master: fmi2SetReal (if inputs), fmi2DoStep,
    fmi2GetReal (if outputs) per component."""
    return sum(bool(s.inputs) + 1 + bool(s.outputs) for s in specs)


H = 1e-3   # s, the communication step of the single-call timings


class StepRefused(RuntimeError):
    """A timed call returned a status other than fmi2OK: the figure would time the refusal path."""


def _bare_steps(do_step, clock, n: int, h: float = H) -> int:
    """n fmi2DoStep calls through a bare bound call (StepCalls.do_step), each from the communication point the
    previous one reached (clock.value + h: the FMUs refuse a step that does not continue the last one); the
    statuses OR-ed (0: every step done). The clock is set before each call, as the master's Python loop does."""
    t, bad = clock.value, 0
    for _ in range(n):
        clock.value = t
        bad |= do_step()
        t += h
    clock.value = t
    return bad


def _argtypes_steps(do_step, c, clock, n: int, h: float = H) -> int:
    """The same through FMPy's function with argtypes (time and step as Python floats)."""
    t, bad = clock.value, 0
    for _ in range(n):
        bad |= do_step(c, t, h, 1)
        t += h
    clock.value = t
    return bad


def _repeated(call, n: int) -> int:
    bad = 0
    for _ in range(n):
        bad |= call()
    return bad


def _best_us(routes: dict, rounds: int, n: int) -> dict:
    """Microseconds per call, best of `rounds`; routes: name -> a function making n calls and returning their
    statuses OR-ed, which must be 0 (a refused call is not the figure's call)."""
    best = {name: float("inf") for name in routes}
    for _ in range(rounds):
        for name, run in routes.items():
            t0 = time.perf_counter()
            bad = run()
            best[name] = min(best[name], (time.perf_counter() - t0) / n * 1e6)
            if bad:
                raise StepRefused(f"{name}: a timed call returned status {bad} (not fmi2OK)")
    return best


def bare_call_costs(fmu: Path, rounds: int = 5, n: int = 20000) -> dict:
    """Microseconds per call from Python through the bare bound calls (StepCalls) of one FMU
    (the reference: fmi2GetReal of one value, fmi2DoStep stepping forward by 1 ms from the last
    communication point, the clock set before each call), best of `rounds`; every call checked fmi2OK."""
    clock = fmi2Real(0.0)
    with FmuInstance(fmu, "reference") as inst:
        inst.initialize(0.0)
        lean = inst.lean_calls([], ["f_ref"], clock, H)
        return _best_us({"fmi2GetReal": lambda: _repeated(lean.get_outputs, n),
                         "fmi2DoStep": lambda: _bare_steps(lean.do_step, clock, n)}, rounds, n)


def call_costs(rounds: int = 7, n: int = 20000) -> dict:
    """Microseconds per call, best of `rounds`: the argtypes route and the bare bound route (fmi2DoStep
    stepping forward, as in bare_call_costs; both fmi2DoStep routes continue the same instance's time)."""
    clock = fmi2Real(0.0)
    with FmuInstance(paths.fmu_dir() / "ForceReference.fmu", "reference") as inst:
        inst.initialize(0.0)
        lean = inst.lean_calls([], ["f_ref"], clock, H)
        c, do_step, _, get_real = inst.step_functions()
        vr, out = inst.real_refs(["f_ref"]), lean.out
        return _best_us({"fmi2GetReal, argtypes": lambda: _repeated(lambda: get_real(c, vr, 1, out), n),
                         "fmi2GetReal, bare bound": lambda: _repeated(lean.get_outputs, n),
                         "fmi2DoStep, argtypes": lambda: _argtypes_steps(do_step, c, clock, n),
                         "fmi2DoStep, bare bound": lambda: _bare_steps(lean.do_step, clock, n)}, rounds, n)


def measure(rounds: int = 7, before: str = BEFORE, echo=print) -> dict:
    specs = table_ii_specs()
    old = master_at(before)
    routes = {"master": lambda: simulate(specs, STOP, loop="python"), "floor": lambda: floor_loop(specs, STOP)}
    if old is not None:
        routes = {"before": lambda: old.simulate(specs, STOP), **routes}
    else:
        echo(f"(no `before` route: cannot read usmforce/cosim/master.py at {before} with git)")
    times = alternate(routes, rounds, echo)
    ratios = {}
    if "before" in times:
        ratios["before / master"] = [b / m for b, m in zip(times["before"], times["master"])]
    ratios["master / floor"] = [m / f for m, f in zip(times["master"], times["floor"])]
    return {"rounds": rounds, "before": before if old is not None else None, "times": times, "ratios": ratios,
            "calls_us": call_costs(rounds)}


def render(d: dict) -> str:
    lines = ["| route (10 s Table II loop, pythonfmu FMUs) | best | median | real-time factor (best) |",
             "|---|---|---|---|"]
    label = {"before": f"master before (`{d['before']}`)", "master": "master now", "floor": "floor: the 8 FMI calls per step only"}
    for name, v in d["times"].items():
        lines.append(f"| {label[name]} | {min(v):.3f} s | {statistics.median(v):.3f} s | {STOP / min(v):.1f}x |")
    lines += ["", "| ratio, per round | min | median | max |", "|---|---|---|---|"]
    for name, v in d["ratios"].items():
        lines.append(f"| {name} | {min(v):.2f} | {statistics.median(v):.2f} | {max(v):.2f} |")
    lines += ["", "| one call of the reference FMU (pythonfmu) | us per call, best |", "|---|---|"]
    lines += [f"| {name} | {us:.2f} |" for name, us in d["calls_us"].items()]
    return "\n".join(lines) + "\n"


def render_routes(d: dict) -> str:
    """The side-by-side table of benchmarks.compare (markdown)."""
    setup = min(d["times"]["native, master, compiled loop, set-up + 1 step"])
    lines = ["| route (10 s Table II loop, BCITSMC, Gauss-Seidel unless noted) | best | median | spread (max/min) "
             "| real-time factor (best) |", "|---|---|---|---|---|"]
    for name, v in d["times"].items():
        rtf = "-" if "set-up" in name else f"{STOP / min(v):.0f}x"
        lines.append(f"| {name} | {min(v) * 1e3:.1f} ms | {statistics.median(v) * 1e3:.1f} ms | {max(v) / min(v):.2f} | {rtf} |")
    best_c = min(d["times"]["native, master, compiled loop"])
    lines += [f"| native, master, compiled loop: stepping only (best run - best set-up) | {(best_c - setup) * 1e3:.1f} ms | "
              f"| | {STOP / (best_c - setup):.0f}x |"]
    lines += ["", "| ratio, per round | min | median | max |", "|---|---|---|---|"]
    for name, v in d["ratios"].items():
        lines.append(f"| {name} | {min(v):.2f} | {statistics.median(v):.2f} | {max(v):.2f} |")
    lines += ["", f"FMI calls per step (both flavours): {d['calls_per_step']}.", "",
              "| one call of the reference FMU, from Python (bare bound StepCalls) | pythonfmu | native |", "|---|---|---|"]
    cu = d["calls_us_from_python"]
    for call in ("fmi2GetReal", "fmi2DoStep"):
        lines.append(f"| {call} (us, best) | {cu['pythonfmu'][call]:.2f} | {cu['native'][call]:.2f} |")
    lines.append(f"| a native call from the compiled loop, ((run - set-up) - floor) / (steps x calls), median (us) | | "
                 f"{d['setup_subtracted_fmi_us_per_call_from_c']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.calls", description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--before", default=BEFORE, help="commit of the master to compare with (default %(default)s)")
    args = ap.parse_args(argv)
    print(render(measure(args.rounds, args.before)), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
