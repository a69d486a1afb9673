"""`usmforce bench`: how fast the project does its job, measured side by side in one run.

Scenario: Table II, BCITSMC, 0.5 Hz S-curve, 10 s of simulated time (scenarios/paper/base.toml).
Ratios within one run are the numbers to trust on a shared, noisy machine; each timing is the
best of `repeat` runs. Measured:

- loop_fmu: the three FMUs through the project's master (Gauss-Seidel and Jacobi): wall time and
  real-time factor (simulated time / wall time);
- loop_cores: the same loop on the pure cores in-process (usmforce.cosim.cores): the FMI overhead
  ratio fmu / cores;
- libcosim: the same SSP in libcosim (Jacobi): ratio to the project's Jacobi master;
- omsimulator: the native SSP in OMSimulator's C++ program, whole process, when $OMSIMULATOR_HOME
  names an installation (else "not installed");
- plant: the plant FMU alone (one 1 ms communication step through FMI) and its core (one step,
  and one inner integration step);
- batch: throughput (runs per second) of a 12-run sweep (5 s each) on 1 and 2 worker processes,
  timed as the whole `usmforce batch`-equivalent call in a child process, and the scaling ratio;
- memory: peak resident memory of a single run and of a batch (child processes, ru_maxrss);
- growth: wall time and result-array size for 5 s and 10 s, and for 3 vs all recorded columns.

- routes (issue 15): the 10 s Table II loop side by side in alternating rounds: pythonfmu and
  native FMUs in the master with the compiled loop and with the Python loop, the native FMUs in
  libcosim, and the plain C loop in one process (the floor: benchmarks/floor.c linked with
  the three cores, no FMI); every master route's rows are first checked against the floor's, bit
  for bit; FMI calls per step and us per call of each flavour;
- big_batch: `usmforce batch` of 1000 10 s runs (a sweep over plant.seed) with the native FMUs on
  2 workers (USMFORCE_BENCH_BATCH_RUNS=N changes the count, 0 skips it), its whole-command time
  beside the sum of its runs' simulate() time (metrics.json) over the workers, and master_pool: the
  same runs through the master alone in 2 processes (what the per-run files cost).

Goals (not asserted anywhere): loop at least 50x real time, FMI overhead at most 25 %, the
master at least as fast as libcosim, 2 workers at least 1.8x one worker.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from usmforce import paths
from usmforce.experiments.scenario import load
from benchmarks.compare import STOP, big_batch, master_pool, report, routes, scenario_path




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
    sc = load(scenario_path())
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
        from benchmarks.libcosim import simulate_libcosim
        out["libcosim_s"] = _best(lambda: simulate_libcosim(paths.ssp_dir(), stop=STOP), repeat)
        out["libcosim_over_master_jacobi"] = out["libcosim_s"] / out["fmu_jacobi_s"]
    except ImportError as exc:  # libcosimpy is a test extra
        out["libcosim_s"] = None
        out["libcosim_note"] = f"not measured: {exc}"
    out.update(omsimulator_timing(repeat))
    return out


def omsimulator_timing(repeat: int) -> dict:
    """OMSimulator's C++ program (the installation $OMSIMULATOR_HOME names) on the native SSP as built:
    10 s at the SSD's 1 ms, whole process (start-up, unpacking, a .mat result written), best of `repeat`."""
    home = os.environ.get("OMSIMULATOR_HOME")
    exe = Path(home) / "bin" / "OMSimulator" if home else None
    if exe is None or not exe.is_file():
        return {"omsimulator_s": None, "omsimulator_note": "not installed (set OMSIMULATOR_HOME)"}
    ssp = paths.ssp_dir() / "native" / paths.ARCHIVE
    with tempfile.TemporaryDirectory(prefix="usmforce_bench_oms_") as tmp:
        def run_once():
            subprocess.run([str(exe), f"--stopTime={STOP!r}", "--resultFile=r.mat", f"--tempDir={tmp}", str(ssp)],
                           cwd=tmp, env={"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": tmp},
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True, timeout=300)
        return {"omsimulator_s": _best(run_once, repeat)}


def plant_timings(repeat: int) -> dict:
    """The plant core's and FMU's step, and what the drive lag and the sensor filter cost the core: the default
    plant against the same core with the earlier plant's settings (IDEAL_CHAIN), in alternating rounds."""
    import statistics
    from usmforce.plant.stage import IDEAL_CHAIN, USMStage
    from usmforce.fmi.fmu import FmuInstance
    n = 5000
    core = USMStage({})
    earlier = USMStage(IDEAL_CHAIN)

    def stepper(st):
        def run():
            for k in range(n):
                st.step(k * 1e-3, 1e-3, 0.8)
        return run
    run_core = stepper(core)
    t_core = _best(run_core, repeat) / n
    ratios = [_best(run_core, 1) / _best(stepper(earlier), 1) for _ in range(max(3, repeat))]
    substeps = max(1, round(1e-3 / core.h_max))
    with FmuInstance(paths.fmu_dir() / "USMPlant.fmu", "bench_plant") as fmu:
        fmu.initialize(0.0)
        fmu.set_inputs(["u"], [0.8])
        c, do_step, _, _ = fmu.step_functions()
        clock = [0.0]

        def run_fmu():   # every repeat continues from the last communication point (a step back is refused)
            t, bad = clock[0], 0
            for _ in range(n):
                bad |= do_step(c, t, 1e-3, 1)
                t += 1e-3
            clock[0] = t
            if bad:
                raise RuntimeError(f"plant FMU: a timed fmi2DoStep returned status {bad} (not fmi2OK)")
        t_fmu = _best(run_fmu, repeat) / n
    return {"core_step_us": t_core * 1e6, "inner_steps_per_ms": substeps, "inner_step_us": t_core * 1e6 / substeps,
            "fmu_step_us": t_fmu * 1e6, "fmu_over_core": t_fmu / t_core,
            "lag_filter_over_ideal_chain": statistics.median(ratios),
            "lag_filter_over_ideal_chain_range": [min(ratios), max(ratios)]}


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
              f"simulate_scenario(load({str(scenario_path())!r}))")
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
        (Path(tmp) / "short.toml").write_text(SHORT.format(base=scenario_path()))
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


def suite_timings() -> dict:
    """`usmforce suite paper --flavour native --workers 2` with every file written (time series, metrics,
    provenance, tables, the figures), whole command in a child process, beside the simulation alone: the
    sum of the runs' simulate() wall times (metrics.json) over the two workers."""
    with tempfile.TemporaryDirectory(prefix="usmforce_bench_") as tmp:
        code = ("from usmforce.studies.suite import run_suite;"
                f"run_suite('paper', {tmp!r}, echo=lambda *a: None, workers=2, flavour='native')")
        wall, _ = _child(code)
        walls = [json.loads(m.read_text())["wall_time_s"] for m in Path(tmp, "paper").glob("*/metrics.json")]
    return {"runs": len(walls), "wall_s": wall, "simulation_s": sum(walls) / 2, "per_run_s": wall / len(walls)}


def growth(repeat: int) -> dict:
    from usmforce.cosim.master import simulate
    sc = load(scenario_path())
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


def machine() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def run(repeat: int = 3, out: Path | None = None, echo=print, batch_runs: int | None = None) -> dict:
    """batch_runs: runs of the big native batch (default $USMFORCE_BENCH_BATCH_RUNS, else 1000; 0 skips it)."""
    from benchmarks.calls import render_routes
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
    echo("suite paper (native, 2 workers) ...")
    data["suite"] = suite_timings()
    data["memory"]["batch_peak_rss_mib"] = data["batch"]["workers_2_peak_rss_mib"]
    if batch_runs:
        echo(f"batch of {batch_runs} native runs on 2 workers ...")
        data["big_batch"] = big_batch(batch_runs)
        data["master_pool"] = master_pool(batch_runs)
    table = render(data) + "\n" + render_routes(data["routes"])
    if "big_batch" in data:
        bb = data["big_batch"]
        table += batch_line(bb)
        mp = data["master_pool"]
        table += (f"\nThe same {mp['runs']} runs through the master alone (simulate() in {mp['workers']} processes, "
                  f"no per-run files): {mp['wall_s']:.1f} s ({mp['runs_per_s']:.1f} runs/s)\n")
    return report(data, table, out, echo)


def batch_line(bb: dict) -> str:
    """The big batch's whole-command time beside its runs' simulate() time over the workers (issue 37, item 4)."""
    return (f"\n`{bb['command']}`: {bb['wall_s']:.1f} s wall for {bb['runs']} runs ({bb['runs_per_s']:.1f} runs/s); "
            f"the runs' simulate() time {bb['simulate_sum_s']:.1f} s, over {bb['workers']} workers "
            f"{bb['simulation_s']:.1f} s: batch / simulation = {bb['batch_over_simulation']:.2f} (goal <= 1.2)\n")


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
        ("native SSP in OMSimulator's C++ program (its Jacobi-like master)",
         lp.get("omsimulator_note", "not measured") if lp.get("omsimulator_s") is None else f"{lp['omsimulator_s']:.3f} s",
         "whole process: start-up, unpacking the .ssp, a .mat written (docs/other-tools.md)"),
        ("plant FMU, one 1 ms step", f"{pl['fmu_step_us']:.1f} us", f"{pl['fmu_over_core']:.2f}x its core"),
        ("plant core: drive lag + sensor filter vs without (plant_ideal_chain)",
         f"{pl['lag_filter_over_ideal_chain']:.2f}x",
         "median of alternating rounds, range {:.2f}-{:.2f}".format(*pl["lag_filter_over_ideal_chain_range"])),
        ("plant core, one 1 ms step", f"{pl['core_step_us']:.1f} us",
         f"{pl['inner_steps_per_ms']} inner steps of {pl['inner_step_us']:.2f} us"),
        (f"batch, {BATCH_RUNS} runs of 5 s, 1 worker", f"{b['workers_1_s']:.2f} s",
         f"{b['workers_1_runs_per_s']:.2f} runs/s (whole command, process start included)"),
        (f"batch, {BATCH_RUNS} runs of 5 s, 2 workers", f"{b['workers_2_s']:.2f} s",
         f"{b['workers_2_runs_per_s']:.2f} runs/s, scaling {b['scaling_2_over_1']:.2f}x (goal >= 1.8)"),
        (f"`usmforce suite paper`, {d['suite']['runs']} runs of 6-10 s, native, 2 workers, every file",
         f"{d['suite']['wall_s']:.1f} s", f"simulation alone {d['suite']['simulation_s']:.1f} s (the runs' simulate() "
         f"time / 2 workers); {1e3 * d['suite']['per_run_s']:.0f} ms per run in all"),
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
