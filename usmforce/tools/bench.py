"""`usmforce bench`: how fast the project does its job, measured side by side in one run.

Scenario: Table II, BCITSMC, 0.5 Hz S-curve, 10 s of simulated time (scenarios/paper/base.toml).
Ratios within one run are the numbers to trust on a shared, noisy machine; each timing is the
best of `repeat` runs. Measured:

- loop_fmu: the three FMUs through the project's master (Gauss-Seidel and Jacobi): wall time and
  real-time factor (simulated time / wall time);
- loop_cores: the same loop on the pure cores in-process (usmforce.cosim.cores): the FMI overhead
  ratio fmu / cores;
- libcosim: the same SSP in libcosim (Jacobi): ratio to the project's Jacobi master;
- plant: the plant FMU alone (one 1 ms communication step through FMI) and its core (one step,
  and one inner integration step);
- batch: throughput (runs per second) of a 12-run sweep (5 s each) on 1 and 2 worker processes,
  timed as the whole `usmforce batch`-equivalent call in a child process, and the scaling ratio;
- memory: peak resident memory of a single run and of a batch (child processes, ru_maxrss);
- growth: wall time and result-array size for 5 s and 10 s, and for 3 vs all recorded columns.

- routes (issue 15): the 10 s Table II loop side by side in alternating rounds: pythonfmu and
  native FMUs in the master with the compiled loop and with the Python loop, the native FMUs in
  libcosim, and the plain C loop in one process (the floor: usmforce/cosim/c/floor.c linked with
  the three cores, no FMI); every master route's rows are first checked against the floor's, bit
  for bit; FMI calls per step and us per call of each flavour;
- big_batch: `usmforce batch` of 1000 10 s runs (a sweep over plant.seed) with the native FMUs on
  2 workers (USMFORCE_BENCH_BATCH_RUNS=N changes the count, 0 skips it), and master_pool: the
  same runs through the master alone in 2 processes (what the per-run files cost).

Goals (not asserted anywhere): loop at least 50x real time, FMI overhead at most 25 %, the
master at least as fast as libcosim, 2 workers at least 1.8x one worker.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from usmforce import paths
from usmforce.experiments.scenario import load

STOP = 10.0


def _scenario() -> Path:
    """The benchmarked run: the paper's base scenario (10 s, 0.5 Hz S-curve, BCITSMC)."""
    return paths.shipped_scenarios() / "paper" / "base.toml"


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _specs(sc):
    from usmforce.experiments.run import parameter_overrides
    from usmforce.ssp.read import SspFolder
    from usmforce.cosim.system import component_specs
    with SspFolder(sc.system) as folder:
        return component_specs(folder.ssd(sc.variant), parameter_overrides(sc, folder))


def loop_timings(repeat: int) -> dict:
    from usmforce.cosim.cores import simulate_cores
    from usmforce.cosim.master import simulate
    sc = load(_scenario())
    specs = _specs(sc)
    params = {s.name: s.parameters for s in specs}
    out = {}
    out["fmu_gauss_seidel_s"] = _best(lambda: simulate(specs, STOP), repeat)
    out["fmu_jacobi_s"] = _best(lambda: simulate(specs, STOP, mode="jacobi"), repeat)
    out["cores_s"] = _best(lambda: simulate_cores(sc.variant, params["plant"], params["controller"],
                                                  params["reference"], stop=STOP), repeat)
    out["real_time_factor"] = STOP / out["fmu_gauss_seidel_s"]
    out["fmi_overhead_ratio"] = out["fmu_gauss_seidel_s"] / out["cores_s"]
    try:
        from usmforce.cosim.libcosim import simulate_libcosim
        out["libcosim_s"] = _best(lambda: simulate_libcosim(paths.ssp_dir(), stop=STOP), repeat)
        out["libcosim_over_master_jacobi"] = out["libcosim_s"] / out["fmu_jacobi_s"]
    except ImportError as exc:  # libcosimpy is a test extra
        out["libcosim_s"] = None
        out["libcosim_note"] = f"not measured: {exc}"
    return out


def plant_timings(repeat: int) -> dict:
    from usmforce.plant.stage import USMStage
    from usmforce.fmi.fmu import FmuInstance
    n = 5000
    core = USMStage({})

    def run_core():
        for k in range(n):
            core.step(k * 1e-3, 1e-3, 0.8)
    t_core = _best(run_core, repeat) / n
    substeps = max(1, round(1e-3 / core.h_max))
    with FmuInstance(paths.fmu_dir() / "USMPlant.fmu", "bench_plant") as fmu:
        fmu.initialize(0.0)
        fmu.set_inputs(["u"], [0.8])
        c, do_step, _, _ = fmu.step_functions()

        def run_fmu():
            for k in range(n):
                do_step(c, k * 1e-3, 1e-3, 1)
        t_fmu = _best(run_fmu, repeat) / n
    return {"core_step_us": t_core * 1e6, "inner_steps_per_ms": substeps, "inner_step_us": t_core * 1e6 / substeps,
            "fmu_step_us": t_fmu * 1e6, "fmu_over_core": t_fmu / t_core}


def _child(code: str) -> tuple:
    """Run python code in a child; (wall s, child peak RSS MiB)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError(f"benchmark child failed: {code}\n{p.stderr[-2000:]}")
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(peak, before) / 1024.0


def memory() -> dict:
    single = ("from usmforce.experiments.scenario import load; from usmforce.experiments.run import simulate_scenario;"
              f"simulate_scenario(load({str(_scenario())!r}))")
    _, rss_single = _child(single)
    return {"single_run_peak_rss_mib": rss_single}


BATCH_RUNS = 12
SHORT = """base = "{base}"
stop_time = 5.0
metrics_window = [2.0, 5.0]
"""
SWEEP = """base = "short.toml"
[axes]
"plant.seed" = {seeds}
"""


def batch_timings() -> dict:
    out = {}
    with tempfile.TemporaryDirectory(prefix="usmforce_bench_") as tmp:
        (Path(tmp) / "short.toml").write_text(SHORT.format(base=_scenario()))
        sweep = Path(tmp) / "bench_sweep.toml"
        sweep.write_text(SWEEP.format(seeds=list(range(BATCH_RUNS))))
        for workers in (1, 2):
            res = Path(tmp) / f"out{workers}"
            code = ("from usmforce.batch.runner import run_batch;"
                    f"run_batch({str(sweep)!r}, out={str(res)!r}, workers={workers}, echo=lambda *a: None, plots=False)")
            wall, rss = _child(code)
            out[f"workers_{workers}_s"] = wall
            out[f"workers_{workers}_runs_per_s"] = BATCH_RUNS / wall
            out[f"workers_{workers}_peak_rss_mib"] = rss
    out["scaling_2_over_1"] = out["workers_1_s"] / out["workers_2_s"]
    return out


def growth(repeat: int) -> dict:
    from usmforce.cosim.master import simulate
    sc = load(_scenario())
    specs = _specs(sc)
    out = {}
    for stop in (5.0, 10.0):
        res = None

        def run():
            nonlocal res
            res = simulate(specs, stop)
        out[f"wall_{stop:g}s"] = _best(run, repeat)
        out[f"result_bytes_{stop:g}s"] = res.data.nbytes
    few = ["reference.f_ref", "plant.f", "controller.u"]
    res = simulate(specs, 10.0, record=few)
    out["result_bytes_10s_3cols"] = res.data.nbytes
    out["wall_ratio_10_over_5"] = out["wall_10s"] / out["wall_5s"]
    out["bytes_ratio_10_over_5"] = out["result_bytes_10s"] / out["result_bytes_5s"]
    return out


# ---- issue 15: both flavours side by side, the compiled loop, libcosim and the plain C floor ----------
FLOOR_SOURCE = Path(__file__).resolve().parents[1] / "cosim" / "c" / "floor.c"
FLOOR_MODELS = {"ForceReference": "FLOOR_REFERENCE", "BCITSMC": "FLOOR_CONTROLLER", "USMPlant": "FLOOR_PLANT"}


def build_floor(where: Path):
    """The plain C loop (usmforce/cosim/c/floor.c) linked with the three model cores and their
    generated bindings (the native FMUs' sources, usmforce.tools.native_build), loaded."""
    import ctypes
    from usmforce.tools import native_build
    by_model = {s.model: s for s in native_build.specs()}
    src = Path(where) / "sources"
    for model in FLOOR_MODELS:
        native_build.stage_sources(by_model[model], src, "{floor}")
    shutil.copyfile(FLOOR_SOURCE, src / "floor.c")
    cc = native_build.compiler()
    if not cc:
        raise RuntimeError("the floor needs a C compiler (gcc or $CC)")
    objs = []
    for c in sorted(src.glob("*.c")):
        flags = [f for f in native_build.CFLAGS if c.name != "floor.c" or f != "-fvisibility=hidden"]
        model = c.name[:-len("_model.c")] if c.name.endswith("_model.c") else None
        # each binding under its own name; the FMI layer is linked only for usmf_check_var (never called)
        defs = [f"-Dusmf_model={FLOOR_MODELS[model]}"] if model else \
            (["-Dusmf_model=FLOOR_PLANT"] if c.name == "usmf_fmi2.c" else [])
        obj = src.parent / (c.stem + ".o")
        cmd = [cc, *flags, *defs, "-I", str(src), "-c", "-o", str(obj), str(c)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError(f"compiling the floor failed ({' '.join(cmd)}):\n{p.stderr}")
        objs.append(str(obj))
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
    """The 10 s Table II loop on every route, alternating in each round (docs/performance.md,
    "Native FMUs and the compiled loop"); rows of every master route checked against the floor's."""
    import statistics
    import numpy as np
    from usmforce.cosim import benchmark as bm
    from usmforce.cosim.master import simulate
    py, nat = bm.flavour_specs("python"), bm.flavour_specs("native")
    with tempfile.TemporaryDirectory(prefix="usmforce_floor_") as tmp:
        lib = build_floor(Path(tmp))
        floor_rows = floor_run(lib, nat, STOP)
        for name, specs in (("pythonfmu", py), ("native", nat)):
            for loop in ("compiled", "python"):
                rows = simulate(specs, STOP, loop=loop).data
                if not np.array_equal(rows.view(np.uint64), floor_rows.view(np.uint64)):
                    raise RuntimeError(f"{name} FMUs, {loop} loop: rows differ from the plain C loop's")
        r = {"pythonfmu, master, compiled loop": lambda: simulate(py, STOP, loop="compiled"),
             "pythonfmu, master, Python loop": lambda: simulate(py, STOP, loop="python"),
             "native, master, compiled loop": lambda: simulate(nat, STOP, loop="compiled"),
             "native, master, Python loop": lambda: simulate(nat, STOP, loop="python"),
             "native, master, compiled loop, Jacobi": lambda: simulate(nat, STOP, mode="jacobi", loop="compiled"),
             "native, master, compiled loop, set-up + 1 step": lambda: simulate(nat, 1e-3, loop="compiled"),
             "plain C loop in one process (floor)": lambda: floor_run(lib, nat, STOP)}
        try:
            from usmforce.cosim.libcosim import simulate_libcosim
            lc = bm.table_ii_system("native")
            over = {"reference": bm.PAPER_REFERENCE}
            r["native, libcosim (Jacobi)"] = lambda: simulate_libcosim(lc, stop=STOP, overrides=over)
            r["native, libcosim, set-up + 1 step"] = lambda: simulate_libcosim(lc, stop=1e-3, overrides=over)
        except ImportError as exc:   # libcosimpy is a test extra
            echo(f"(no libcosim route: {exc})")
        times = bm.alternate(r, rounds, echo)
    t = times
    per_round = {
        "native compiled / floor": [a / b for a, b in zip(t["native, master, compiled loop"], t["plain C loop in one process (floor)"])],
        "native Python loop / compiled loop": [a / b for a, b in zip(t["native, master, Python loop"], t["native, master, compiled loop"])],
        "pythonfmu Python loop / compiled loop": [a / b for a, b in zip(t["pythonfmu, master, Python loop"],
                                                                        t["pythonfmu, master, compiled loop"])],
        "pythonfmu / native (compiled loops)": [a / b for a, b in zip(t["pythonfmu, master, compiled loop"],
                                                                      t["native, master, compiled loop"])],
        "native stepping only (run - set-up) / floor": [
            (a - s) / b for a, s, b in zip(t["native, master, compiled loop"], t["native, master, compiled loop, set-up + 1 step"],
                                           t["plain C loop in one process (floor)"])]}
    if "native, libcosim (Jacobi)" in t:
        per_round["libcosim / native master (Jacobi, compiled)"] = [
            a / b for a, b in zip(t["native, libcosim (Jacobi)"], t["native, master, compiled loop, Jacobi"])]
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
        sweep.write_text(f'base = "{_scenario()}"\n[axes]\n"plant.seed" = {list(range(runs))}\n')
        cmd = [sys.executable, "-m", "usmforce.cli", "batch", str(sweep), "--workers", str(workers), "--flavour", "native",
               "--out", str(Path(tmp) / "out")] + (["--metrics-only"] if metrics_only else [])
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode:
            raise RuntimeError(f"benchmark batch failed: {' '.join(cmd)}\n{p.stderr[-2000:]}")
    return {"runs": runs, "workers": workers, "wall_s": wall, "runs_per_s": runs / wall,
            "command": f"usmforce batch <sweep of {runs} plant.seed values> --workers {workers} --flavour native"
                       + (" --metrics-only" if metrics_only else "")}


def _seed_run(seed: int) -> float:
    """One 10 s Table II run of the native FMUs with plant.seed = seed; its last force sample."""
    from usmforce.cosim import benchmark as bm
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


def machine() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def run(repeat: int = 3, out: Path | None = None, echo=print, batch_runs: int | None = None) -> dict:
    """batch_runs: runs of the big native batch (default $USMFORCE_BENCH_BATCH_RUNS, else 1000; 0 skips it)."""
    from usmforce.cosim.benchmark import render_routes
    if batch_runs is None:
        batch_runs = int(os.environ.get("USMFORCE_BENCH_BATCH_RUNS", "1000"))
    data = {"scenario": "Table II, BCITSMC, 0.5 Hz, 10 s simulated", "machine": machine()}
    echo("routes (both flavours, compiled and Python loop, libcosim, plain C) ...")
    data["routes"] = routes(max(3, 2 * repeat + 1), echo)
    echo("loop ...")
    data["loop"] = loop_timings(repeat)
    echo("plant ...")
    data["plant"] = plant_timings(repeat)
    echo("growth ...")
    data["growth"] = growth(repeat)
    echo("memory ...")
    data["memory"] = memory()
    echo("batch ...")
    data["batch"] = batch_timings()
    data["memory"]["batch_peak_rss_mib"] = data["batch"]["workers_2_peak_rss_mib"]
    if batch_runs:
        echo(f"batch of {batch_runs} native runs on 2 workers ...")
        data["big_batch"] = big_batch(batch_runs)
        data["master_pool"] = master_pool(batch_runs)
    table = render(data) + "\n" + render_routes(data["routes"])
    if "big_batch" in data:
        bb = data["big_batch"]
        table += (f"\n`{bb['command']}`: {bb['wall_s']:.1f} s wall for {bb['runs']} runs "
                  f"({bb['runs_per_s']:.1f} runs/s; goal < 30 s)\n")
        mp = data["master_pool"]
        table += (f"\nThe same {mp['runs']} runs through the master alone (simulate() in {mp['workers']} processes, "
                  f"no per-run files): {mp['wall_s']:.1f} s ({mp['runs_per_s']:.1f} runs/s)\n")
    echo(table)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data, indent=2) + "\n")
        out.with_suffix(".md").write_text(table)
    return data


def render(d: dict) -> str:
    lp, pl, gr, mem, b = d["loop"], d["plant"], d["growth"], d["memory"], d["batch"]
    lc = "not measured" if lp.get("libcosim_s") is None else f"{lp['libcosim_s']:.3f} s"
    lc_ratio = "-" if lp.get("libcosim_s") is None else f"{lp['libcosim_over_master_jacobi']:.2f}"
    m = d["machine"]
    rows = [
        ("three-FMU loop, Gauss-Seidel (10 s simulated)", f"{lp['fmu_gauss_seidel_s']:.3f} s",
         f"real-time factor {lp['real_time_factor']:.1f} (goal >= 50)"),
        ("three-FMU loop, Jacobi", f"{lp['fmu_jacobi_s']:.3f} s", ""),
        ("same loop, pure cores in-process", f"{lp['cores_s']:.3f} s",
         f"FMI overhead {100 * (lp['fmi_overhead_ratio'] - 1):.0f} % (goal <= 25 %)"),
        ("same SSP in libcosim (Jacobi)", lc, f"libcosim / master (Jacobi) = {lc_ratio} (goal >= 1)"),
        ("plant FMU, one 1 ms step", f"{pl['fmu_step_us']:.1f} us", f"{pl['fmu_over_core']:.2f}x its core"),
        ("plant core, one 1 ms step", f"{pl['core_step_us']:.1f} us",
         f"{pl['inner_steps_per_ms']} inner steps of {pl['inner_step_us']:.2f} us"),
        (f"batch, {BATCH_RUNS} runs of 5 s, 1 worker", f"{b['workers_1_s']:.2f} s",
         f"{b['workers_1_runs_per_s']:.2f} runs/s (whole command, process start included)"),
        (f"batch, {BATCH_RUNS} runs of 5 s, 2 workers", f"{b['workers_2_s']:.2f} s",
         f"{b['workers_2_runs_per_s']:.2f} runs/s, scaling {b['scaling_2_over_1']:.2f}x (goal >= 1.8)"),
        ("peak memory, single run (process)", f"{mem['single_run_peak_rss_mib']:.0f} MiB", ""),
        ("peak memory, batch with 2 workers", f"{mem['batch_peak_rss_mib']:.0f} MiB", "largest process"),
        ("growth 5 s -> 10 s", f"time x{gr['wall_ratio_10_over_5']:.2f}",
         f"result x{gr['bytes_ratio_10_over_5']:.2f} ({gr['result_bytes_10s'] / 2**20:.2f} MiB at 10 s; "
         f"{gr['result_bytes_10s_3cols'] / 2**20:.2f} MiB with 3 columns)"),
    ]
    lines = [f"Benchmark ({d['scenario']}); {m['cpus']} CPUs, {m['processor']}, Python {m['python']}, "
             f"{m['platform']}, {m['date']}. Command: `usmforce bench`.", "",
             "| measurement | value | note |", "|---|---|---|"]
    lines += [f"| {a} | {b_} | {c} |" for a, b_, c in rows]
    return "\n".join(lines) + "\n"
