"""The routes of `usmforce bench` for the two flavours: the 10 s Table II loop through
pythonfmu and native FMUs in the project's master (compiled and Python loop), the native FMUs in
libcosim, the plain C loop of the three cores in one process (the floor: floor.c, no FMI), and a
large batch of native runs (docs/performance.md)."""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from usmforce import paths

STOP = 10.0  # s, the simulated time of every benchmarked run (the paper's 10 s runs)


def scenario_path() -> Path:
    """The benchmarked run: the paper's base scenario (10 s, 0.5 Hz S-curve, BCITSMC)."""
    return paths.shipped_scenarios() / "paper" / "base.toml"

FLOOR_SOURCE = Path(__file__).resolve().with_name("floor.c")
FLOOR_MODELS = {"ForceReference": "FLOOR_REFERENCE", "BCITSMC": "FLOOR_CONTROLLER", "USMPlant": "FLOOR_PLANT"}


def build_floor(where: Path):
    """The plain C loop (benchmarks/floor.c) linked with the three model cores and their
    generated bindings (the native FMUs' sources, usmforce.builder.native), loaded. Each model's
    sources are compiled in a folder of their own, their fmi2 functions with FMI2_FUNCTION_PREFIX
    <MODEL>_ (every other external name carries the model's prefix already: usmf_ns.h); floor.c
    reads the bindings <MODEL>_usmf_model under its FLOOR_* names."""
    import ctypes
    from usmforce.builder import native as native_build
    from usmforce.builder.versions import FMI2
    by_model = {s.model: s for s in native_build.specs()}
    cc = native_build.compiler()
    if not cc:
        raise RuntimeError("the floor needs a C compiler (gcc or $CC)")

    def compile_c(c: Path, obj: Path, flags: list[str]) -> str:
        cmd = [cc, *flags, "-c", "-o", str(obj), str(c)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError(f"compiling the floor failed ({' '.join(cmd)}):\n{p.stderr}")
        return str(obj)

    objs = []
    for model in FLOOR_MODELS:
        src = Path(where) / model / "sources"
        native_build.stage_sources(by_model[model], src, "{floor}")
        objs += [compile_c(c, src.parent / (c.stem + ".o"),
                           [*native_build.CFLAGS, f"-D{FMI2.prefix.upper()}_FUNCTION_PREFIX={model}_", "-I", str(src)])
                 for c in sorted(src.glob("*.c"))]
    flags = [f for f in native_build.CFLAGS if f != "-fvisibility=hidden"]
    defs = [f"-D{name}={model}_usmf_model" for model, name in FLOOR_MODELS.items()]
    objs.append(compile_c(FLOOR_SOURCE, Path(where) / "floor.o", [*flags, *defs, "-I", str(src)]))
    so = Path(where) / "floor.so"
    p = subprocess.run([cc, "-shared", "-o", str(so), *objs, "-lm"], capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError(f"linking the floor failed:\n{p.stderr}")
    lib = ctypes.CDLL(str(so))
    lib.floor_n_vars.restype = ctypes.c_int64
    lib.floor_vr.argtypes = [ctypes.c_int, ctypes.c_char_p]
    return lib


def floor_run(lib, specs, stop: float, step: float = 1e-3):
    """Rows (usmforce.cosim.cores.COLUMNS) of the plain C loop, with each component's start values
    and the specs' parameters (as the master sets them)."""
    import ctypes
    import numpy as np
    by_name = {s.name: s for s in specs}
    values = []
    for m, comp in enumerate(("reference", "controller", "plant")):
        v = (ctypes.c_double * lib.floor_n_vars(m))()
        lib.floor_start_values(m, v)
        for name, value in by_name[comp].parameters.items():
            vr = lib.floor_vr(m, name.encode())
            if vr < 0:
                raise RuntimeError(f"floor: {comp} has no variable {name!r}")
            v[vr] = float(value)
        values.append(v)
    n = round(stop / step)
    rows = np.empty((n + 1, 8))
    msg = ctypes.create_string_buffer(1024)
    if lib.floor_run(*values, ctypes.c_int64(n), ctypes.c_double(0.0), ctypes.c_double(step),
                     ctypes.c_void_p(rows.ctypes.data), msg, ctypes.c_size_t(len(msg))):
        raise RuntimeError(f"floor: {msg.value.decode()}")
    return rows


def routes(rounds: int = 7, echo=print) -> dict:
    """The 10 s Table II loop on every route (benchmarks.side.route_table), alternating in each round
    (docs/performance.md, "Native FMUs and the compiled loop"); rows of every master route checked against
    the floor's first."""
    import statistics
    from benchmarks import calls as bm
    from benchmarks import side
    nat = bm.flavour_specs("native")
    with tempfile.TemporaryDirectory(prefix="usmforce_floor_") as tmp:
        lib = build_floor(Path(tmp))
        differ = side.checked_rows(bm, lib, floor_run)["differ"]
        if differ:
            raise RuntimeError(f"{', '.join(differ)}: rows differ from the plain C loop's")
        times = bm.alternate(side.route_table(bm, lib, floor_run, echo), rounds, echo)
    t = times
    per_round = side.derived_ratios(t)
    steps = round(STOP / 1e-3)
    calls = bm.calls_per_step(nat)
    fmi_c = [(a - s - f) / (steps * calls) * 1e6 for a, s, f in zip(t["native, master, compiled loop"],
                                                                t["native, master, compiled loop, set-up + 1 step"],
                                                                t["plain C loop in one process (floor)"])]
    return {"rounds": rounds, "times": times, "ratios": per_round, "calls_per_step": calls,
            "setup_subtracted_fmi_us_per_call_from_c": statistics.median(fmi_c),
            "calls_us_from_python": {"pythonfmu": bm.bare_call_costs(paths.fmu_dir() / "ForceReference.fmu"),
                                     "native": bm.bare_call_costs(paths.fmu_dir() / "native" / "ForceReference.fmu")}}


def big_batch(runs: int = 1000, workers: int = 2, metrics_only: bool = True) -> dict:
    """`usmforce batch` of `runs` 10 s Table II runs (a sweep over plant.seed) with the native FMUs
    on `workers` workers, as a child process in the workspace: wall time, runs per second
    (metrics_only: each run keeps its metrics and provenance, no time series or plot)."""
    with tempfile.TemporaryDirectory(prefix="usmforce_bench_batch_") as tmp:
        sweep = Path(tmp) / "seeds.toml"
        sweep.write_text(f'base = "{scenario_path()}"\n[axes]\n"plant.seed" = {list(range(runs))}\n')
        cmd = [sys.executable, "-m", "usmforce.cli", "batch", str(sweep), "--workers", str(workers), "--flavour", "native",
               "--out", str(Path(tmp) / "out")] + (["--metrics-only"] if metrics_only else [])
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode:
            raise RuntimeError(f"benchmark batch failed: {' '.join(cmd)}\n{p.stderr[-2000:]}")
        sim = simulation_time(Path(tmp) / "out" / "runs", runs)
    return {"runs": runs, "workers": workers, "wall_s": wall, "runs_per_s": runs / wall,
            "simulate_sum_s": sim, "simulation_s": sim / workers, "batch_over_simulation": wall / (sim / workers),
            "command": f"usmforce batch <sweep of {runs} plant.seed values> --workers {workers} --flavour native"
                       + (" --metrics-only" if metrics_only else "")}


def simulation_time(runs_dir: Path, runs: int) -> float:
    """The sum of the runs' simulate() wall times (each run's metrics.json, wall_time_s: set-up and simulation,
    no files) of a batch's runs folder; all `runs` of them must be there."""
    import json
    walls = [json.loads(m.read_text())["wall_time_s"] for m in Path(runs_dir).glob("*/metrics.json")]
    if len(walls) != runs:
        raise RuntimeError(f"benchmark batch: {len(walls)} runs' metrics.json in {runs_dir}, expected {runs}")
    return sum(walls)


def _seed_run(seed: int) -> float:
    """One 10 s Table II run of the native FMUs with plant.seed = seed; its last force sample."""
    from benchmarks import calls as bm
    from usmforce.cosim.master import simulate
    from usmforce.cosim.system import component_specs
    from usmforce.ssp.read import SspFolder
    with SspFolder(bm.table_ii_system("native")) as folder:
        specs = component_specs(folder.ssd("BCITSMC"), {"reference": bm.PAPER_REFERENCE, "plant": {"seed": seed}})
    return float(simulate(specs, STOP).data[-1, 4])


def master_pool(runs: int = 1000, workers: int = 2) -> dict:
    """The same runs as big_batch through the master alone (no per-run files): `workers` processes."""
    from concurrent.futures import ProcessPoolExecutor
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_seed_run, range(runs), chunksize=25))
    wall = time.perf_counter() - t0
    return {"runs": runs, "workers": workers, "wall_s": wall, "runs_per_s": runs / wall}


def report(data: dict, table: str, out: Path | None, echo=print) -> dict:
    """Print a benchmark's table and, with `out`, write its data as JSON there and the table beside it (.md)."""
    import json
    echo(table)
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data, indent=2) + "\n")
        out.with_suffix(".md").write_text(table)
    return data
