"""The `usmforce` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .fmu import FmuError
from .interface import ParameterError
from .scenario import ScenarioError
from .ssp import SspError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _user_errors():
    from .run import RunError
    from .newcontroller import TemplateError
    return (FmuError, ParameterError, ScenarioError, SspError, RunError, TemplateError, FileNotFoundError)


def _cmd_build(args) -> int:
    from .build import build
    from .ssp import build_archive
    dest = Path(args.dest)
    for path in build(dest, args.only or None):
        print(f"built {path}")
    print(f"built {build_archive(dest)}")
    return 0


def _cmd_validate(args) -> int:
    from .fmutools import validate_all
    return validate_all([Path(p) for p in args.fmus] or None)


def _cmd_info(args) -> int:
    from .fmutools import info
    print(info(Path(args.fmu)))
    return 0


def _cmd_check_controller(args) -> int:
    from .check import STANDARD, check_controller
    from .scenario import resolve
    rep = check_controller(Path(args.fmu), resolve(args.scenario) if args.scenario else STANDARD,
                           Path(args.parameter_set) if args.parameter_set else None, args.full, args.workers)
    print(rep.text())
    if args.json:
        import json
        Path(args.json).write_text(json.dumps(rep.as_json(), indent=2) + "\n")
    return 0 if rep.ok else 1


def _cmd_new_controller(args) -> int:
    from .newcontroller import new_controller
    for path in new_controller(args.name):
        print(f"wrote {path}")
    print(f"next: edit the law, then `usmforce build` and `usmforce check-controller fmus/{args.name}.fmu`")
    return 0


def _cmd_bench(args) -> int:
    from .bench import run
    if args.repeat < 1:
        print(f"usmforce bench: error: --repeat {args.repeat}: need at least 1 run per timing", file=sys.stderr)
        return 2
    run(repeat=args.repeat, out=Path(args.out))
    return 0


def _cmd_run(args) -> int:
    from .run import RESULTS, run_scenario
    from .scenario import load, resolve
    sc = load(resolve(args.scenario))
    if args.mode:
        sc.mode = args.mode
    o = run_scenario(sc, Path(args.out) if args.out else RESULTS, progress=_progress(sc.stop_time))
    print()
    m = o.metrics
    print(f"{sc.name}: e_rms {m['measured']['e_rms']:.5f} N, e_max {m['measured']['e_max']:.5f} N "
          f"(true force: {m['true']['e_rms']:.5f} / {m['true']['e_max']:.5f} N), "
          f"{sc.stop_time / o.wall:.1f}x real time; results in {o.folder}")
    return 0


def _cmd_suite(args) -> int:
    from .run import RESULTS, run_suite
    run_suite(args.suite, Path(args.out) if args.out else RESULTS)
    return 0


def _cmd_batch(args) -> int:
    from .batch import BatchError, run_batch
    from .run import RunError
    try:
        s = run_batch(args.sweep, args.out, workers=args.workers, scheduler=args.scheduler, engine=args.engine)
    except BatchError as exc:
        print(f"usmforce batch: error: {exc}", file=sys.stderr)
        return 2
    if s.failed:
        raise RunError(f"{s.failed} of {s.total} runs failed (see {s.out / 'batch.md'} and each run's error.json)")
    return 0


def _cmd_tune(args) -> int:
    from .batch import BatchError
    from .tune import tune
    try:
        tune(args.controller, args.scenario, args.budget, args.out, workers=args.workers, scheduler=args.scheduler,
             seed=args.seed, start_set=args.start, cases=args.cases)
    except BatchError as exc:
        print(f"usmforce tune: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _cmd_robust(args) -> int:
    from .batch import BatchError
    from .robust import CASES, run_robust
    try:
        r = run_robust(args.controllers or None, args.cases or CASES, args.only, args.engine, args.workers,
                       args.scheduler, args.out)
    except BatchError as exc:
        print(f"usmforce robust: error: {exc}", file=sys.stderr)
        return 2
    print((r.out / "robust.md").read_text())
    print(f"results in {r.out} (robust.md, robust.json, robust.png)")
    return 0


def _progress(stop):
    def report(k, n):
        print(f"\r  {100 * k // max(n, 1):3d} %", end="", flush=True)
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="usmforce", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build every FMU into fmus/")
    p.add_argument("--dest", default=str(Path(__file__).resolve().parent.parent / "fmus"))
    p.add_argument("--only", nargs="*", help="model names to build (default: all)")
    p.set_defaults(func=_cmd_build)
    p = sub.add_parser("validate", help="run fmpy's validation on every built FMU; non-zero exit on any problem")
    p.add_argument("fmus", nargs="*", help="FMU files (default: fmus/*.fmu)")
    p.set_defaults(func=_cmd_validate)
    p = sub.add_parser("info", help="list an FMU's interface: variables, units, causality, defaults")
    p.add_argument("fmu")
    p.set_defaults(func=_cmd_info)
    p = sub.add_parser("check-controller", help="check any FMU against the controller interface and in closed loop")
    p.add_argument("fmu")
    p.add_argument("--scenario", help="closed-loop scenario (default: scenarios/check/standard.toml)")
    p.add_argument("--parameter-set", help="an .ssv applied to the controller FMU (e.g. a gain set to check)")
    p.add_argument("--full", action="store_true", help="every case of the robustness suite, not the short screen")
    p.add_argument("--json", help="also write the report as JSON to this file")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    p.set_defaults(func=_cmd_check_controller)
    p = sub.add_parser("new-controller", help="write a new controller law and its test from the template")
    p.add_argument("name", help="model name of the new controller FMU, e.g. MYPI")
    p.set_defaults(func=_cmd_new_controller)
    p = sub.add_parser("bench", help="measure real-time factor, FMI overhead, libcosim ratio, batch scaling, memory")
    p.add_argument("--repeat", type=int, default=3, help="timings are the best of this many runs")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "results" / "bench.json"))
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("run", help="run one scenario (TOML); writes CSV, metrics.json and plots")
    p.add_argument("scenario", help="scenario file, or a name under scenarios/")
    p.add_argument("--out", help="results folder (default: results/)")
    p.add_argument("--mode", choices=["gauss-seidel", "jacobi"], help="override the scenario's master mode")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("suite", help="run a suite (scenarios/suites/NAME.toml) and print the table beside the paper's")
    p.add_argument("suite", help="suite name (table1, table2, table3, fig7, paper) or file")
    p.add_argument("--out", help="results folder (default: results/)")
    p.set_defaults(func=_cmd_suite)
    p = sub.add_parser("batch", help="run a sweep (TOML: base scenario x axes) in parallel; resumable")
    p.add_argument("sweep", help="sweep file (scenarios/sweeps/*.toml)")
    p.add_argument("--out", help="results folder (default: results/batch/<sweep name>/)")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler, e.g. tcp://host:8786")
    p.add_argument("--engine", choices=["fmu", "cores"], help="override the sweep's engine (default fmu)")
    p.set_defaults(func=_cmd_batch)
    p = sub.add_parser("tune", help="tune a controller's gains (differential evolution, fixed budget) -> .ssv")
    p.add_argument("controller", help="a registered controller (controller_fmu.LAWS), e.g. BCITSMC")
    p.add_argument("--cases", help="robust objective: training perturbation set (default: "
                                    "scenarios/training/robust.toml)")
    p.add_argument("--scenario", help="nominal objective instead: one training scenario (file, or name under "
                                       "scenarios/)")
    p.add_argument("--budget", type=int, required=True, help="number of evaluations (>= 10); robust: each is "
                                                             "one simulation per training run")
    p.add_argument("--out", help="tuned parameter set (default: results/tuned/CONTROLLER.ssv)")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler")
    p.add_argument("--seed", type=int, default=1, help="optimiser seed (default 1)")
    p.add_argument("--start", nargs="+", help="controller parameter set(s) with the starting gains (e.g. "
                                               "BCITSMC_design; default: the law's table); more than one: the "
                                               "others seed further members of the initial population")
    p.set_defaults(func=_cmd_tune)
    p = sub.add_parser("robust", help="every controller over the perturbation set, both master orders: verdict table, "
                                      "heat-map, JSON")
    p.add_argument("controllers", nargs="*", help="registered laws or controller FMU files (default: every law)")
    p.add_argument("--cases", help="perturbation set (default: scenarios/robust/cases.toml)")
    p.add_argument("--only", nargs="+", metavar="CASE", help="run only these case ids")
    p.add_argument("--engine", choices=["fmu", "cores"], default="fmu",
                   help="fmu: the FMUs in the project's master (default); cores: the bit-identical in-process loop")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler")
    p.add_argument("--out", help="results folder (default: results/robust/<engine>/)")
    p.set_defaults(func=_cmd_robust)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `usmforce info X.fmu | head`
        sys.stderr.close()
        return 0
    except _user_errors() as exc:
        print(f"usmforce {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
