"""The routes of `usmforce bench` (the 10 s Table II loop on every route), defined once: for this checkout's
bench (benchmarks.compare.routes) and as one side of `usmforce bench --against REF` (benchmarks.against).

As a side, this file runs as a script in another checkout: `python -P .../benchmarks/side.py` with that
checkout as PYTHONPATH and cwd, so every import below the standard library's is that checkout's (`-P`:
neither this file's folder nor the cwd shadows it). It imports nothing of its own checkout at module level,
and finds the benchmark helpers where each generation of the project kept them (HELPERS). Protocol: it
prints one JSON line {"ready": [route names], "rows": {...}, "notes": [...]}, then for every line read from
stdin runs every route once and prints one JSON line {route: wall s}; it ends at the end of stdin.
"""
from __future__ import annotations

import hashlib
import importlib
import json
import sys
import tempfile
import time
from pathlib import Path

STOP = 10.0   # s, the simulated time of every benchmarked run

#: (calls, compare, libcosim) modules of each generation: benchmarks/ (now), usmforce.tools.bench (issue 34
#: before benchmarks/ left the package), usmforce.cosim.benchmark + usmforce.tools.bench_routes (round 2)
HELPERS = (("benchmarks.calls", "benchmarks.compare", "benchmarks.libcosim"),
           ("usmforce.tools.bench.calls", "usmforce.tools.bench.compare", "usmforce.cosim.libcosim"),
           ("usmforce.cosim.benchmark", "usmforce.tools.bench_routes", "usmforce.cosim.libcosim"))

FLOOR = "plain C loop in one process (floor)"
NATIVE = "native, master, compiled loop"
SETUP = "native, master, compiled loop, set-up + 1 step"
JACOBI = "native, master, compiled loop, Jacobi"
LIBCOSIM = "native, libcosim (Jacobi)"


def helpers():
    """(calls module, compare module): the first generation of HELPERS this checkout has."""
    for calls, compare, _ in HELPERS:
        try:
            return importlib.import_module(calls), importlib.import_module(compare)
        except ModuleNotFoundError:
            continue
    raise ModuleNotFoundError("no benchmark helpers in this checkout (looked for " +
                              ", ".join(c for c, _, _ in HELPERS) + ")")


def libcosim_function():
    """simulate_libcosim of this checkout; ImportError without libcosimpy (a test extra)."""
    for _, _, lc in HELPERS:
        try:
            return importlib.import_module(lc).simulate_libcosim
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("libcosim"):
                raise
    raise ImportError("no libcosim route in this checkout")


def route_table(bm, lib, floor_run, echo=print) -> dict:
    """Route name -> a function running it once: both flavours in the master (compiled and Python loop), the
    native FMUs with Jacobi, the set-up (+ 1 step), the floor (lib: its loaded library), libcosim if there."""
    from usmforce.cosim.master import simulate
    py, nat = bm.flavour_specs("python"), bm.flavour_specs("native")
    r = {"pythonfmu, master, compiled loop": lambda: simulate(py, STOP, loop="compiled"),
         "pythonfmu, master, Python loop": lambda: simulate(py, STOP, loop="python"),
         NATIVE: lambda: simulate(nat, STOP, loop="compiled"),
         "native, master, Python loop": lambda: simulate(nat, STOP, loop="python"),
         JACOBI: lambda: simulate(nat, STOP, mode="jacobi", loop="compiled"),
         SETUP: lambda: simulate(nat, 1e-3, loop="compiled"),
         FLOOR: lambda: floor_run(lib, nat, STOP)}
    try:
        simulate_libcosim = libcosim_function()
        lc, over = bm.table_ii_system("native"), {"reference": bm.PAPER_REFERENCE}
        r[LIBCOSIM] = lambda: simulate_libcosim(lc, stop=STOP, overrides=over)
        r["native, libcosim, set-up + 1 step"] = lambda: simulate_libcosim(lc, stop=1e-3, overrides=over)
    except ImportError as exc:
        echo(f"(no libcosim route: {exc})")
    return r


def checked_rows(bm, lib, floor_run) -> dict:
    """The master's rows of both flavours and both loops against the plain C loop's, bit for bit:
    {"differ": [routes whose rows differ], "sha256": the floor's rows' digest}."""
    import numpy as np
    from usmforce.cosim.master import simulate
    nat = bm.flavour_specs("native")
    floor_rows = floor_run(lib, nat, STOP)
    differ = []
    for name, flavour in (("pythonfmu", "python"), ("native", "native")):
        specs = bm.flavour_specs(flavour)
        for loop in ("compiled", "python"):
            rows = simulate(specs, STOP, loop=loop).data
            if not np.array_equal(rows.view(np.uint64), floor_rows.view(np.uint64)):
                differ.append(f"{name} FMUs, {loop} loop")
    return {"differ": differ, "sha256": hashlib.sha256(np.ascontiguousarray(floor_rows).tobytes()).hexdigest()}


def derived_ratios(t: dict) -> dict:
    """Per-round ratios between one checkout's routes (t: route -> wall times per round)."""
    def per(a, b):
        return [x / y for x, y in zip(t[a], t[b])]
    out = {}
    if NATIVE in t and FLOOR in t:
        out["native compiled / floor"] = per(NATIVE, FLOOR)
    for flavour in ("native", "pythonfmu"):
        a, b = f"{flavour}, master, Python loop", f"{flavour}, master, compiled loop"
        if a in t and b in t:
            out[f"{flavour} Python loop / compiled loop"] = per(a, b)
    if "pythonfmu, master, compiled loop" in t and NATIVE in t:
        out["pythonfmu / native (compiled loops)"] = per("pythonfmu, master, compiled loop", NATIVE)
    if NATIVE in t and SETUP in t and FLOOR in t:
        out["native stepping only (run - set-up) / floor"] = [(a - s) / b for a, s, b in zip(t[NATIVE], t[SETUP], t[FLOOR])]
    if LIBCOSIM in t and JACOBI in t:
        out["libcosim / native master (Jacobi, compiled)"] = per(LIBCOSIM, JACOBI)
    return out


def main() -> int:
    bm, compare = helpers()
    notes = []
    with tempfile.TemporaryDirectory(prefix="usmforce_side_floor_") as tmp:
        lib = compare.build_floor(Path(tmp))
        rows = checked_rows(bm, lib, compare.floor_run)
        routes = route_table(bm, lib, compare.floor_run, echo=notes.append)
        import usmforce
        import usmforce.plant
        print(json.dumps({"ready": list(routes), "rows": rows, "notes": notes,
                          "modules": [usmforce.__file__, usmforce.plant.__file__]}), flush=True)
        for _ in sys.stdin:                       # one round per line: every route once
            out = {}
            for name, fn in routes.items():
                t0 = time.perf_counter()
                fn()
                out[name] = time.perf_counter() - t0
            print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
