"""The `usmforce` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from usmforce.errors import EXIT_FAILED, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_USAGE, EXIT_VERDICT, UsageError, \
    UsmforceError, environment_error
from usmforce.runtime.interface import ParameterError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value




def _cmd_init(args) -> int:
    from usmforce import paths
    from usmforce.tools.init import copy_scenarios
    written, kept = copy_scenarios(paths.workspace() / "scenarios", force=args.force)
    print(f"wrote {len(written)} scenario files into {paths.workspace() / 'scenarios'}"
          + (f"; kept {len(kept)} that exist (--force overwrites them)" if kept else ""))
    print("next: usmforce build && usmforce run paper/base")
    return 0


def _cmd_build(args) -> int:
    from usmforce import paths
    from usmforce.tools.build import build_flavours
    dest = Path(args.dest) if args.dest else paths.fmu_dir()
    for line in build_flavours(dest, args.only or None, args.flavour):
        print(line)
    return 0


def _cmd_validate(args) -> int:
    from usmforce.fmi.tools import validate_all
    return validate_all([Path(p) for p in args.fmus] or None)


def _cmd_info(args) -> int:
    from usmforce.fmi.tools import info
    print(info(Path(args.fmu)))
    return 0


def _ports(pairs) -> dict:
    """--ports x=In1 f=In2 ... as the scenario key `ports`; UsageError for a pair without '='."""
    from usmforce.errors import UsageError
    out = {}
    for pair in pairs or ():
        role, eq, own = pair.partition("=")
        if not eq or not role or not own:
            raise UsageError(f"--ports {pair!r}: write ROLE=NAME, e.g. x=In1 (roles: x, f, f_ref, u)")
        out[role] = own
    if out:   # the scenario's own check of the names, with its messages
        from usmforce.experiments.scenario import check_ports
        check_ports({"ports": out}, "--ports", "(given)")
    return out


def _cmd_check_controller(args) -> int:
    from usmforce.tools.check import check_controller
    from usmforce.experiments.scenario import resolve
    from usmforce.errors import UsageError
    from usmforce.files import not_regular
    why = not_regular(Path(args.fmu))
    if why is not None:   # nothing to check: a usage error, not a failed check
        raise UsageError(f"{args.fmu}: {why}")
    from usmforce.tools.system_cache import use_cached_system
    use_cached_system(lambda text: print(text, file=sys.stderr))   # outside a build: the user's cached one
    rep = check_controller(Path(args.fmu), resolve(args.scenario) if args.scenario else None,
                           Path(args.parameter_set) if args.parameter_set else None, args.full, args.workers,
                           flavour=args.flavour, ports=_ports(args.ports))
    print(rep.text())
    if args.json:
        import json
        Path(args.json).write_text(json.dumps(rep.as_json(), indent=2) + "\n")
    return 0 if rep.ok else 1


def _cmd_new_controller(args) -> int:
    from usmforce import paths
    from usmforce.tools.newcontroller import new_controller, new_standalone
    if args.standalone or paths.CHECKOUT is None:
        written = new_standalone(args.name, paths.workspace())
        for path in written:
            print(f"wrote {path}")
        print(f"next: edit the law in {written[0].name}, then `python -m pythonfmu build -f {written[0].name}` and "
              f"`usmforce check-controller {args.name}.fmu` (or `python -m pytest {written[1].name}`)")
        return 0
    for path in new_controller(args.name):
        print(f"wrote {path}")
    print(f"next: edit the law, then `usmforce build` and `usmforce check-controller fmus/{args.name}.fmu`")
    return 0


def _cmd_bench(args) -> int:
    from usmforce import paths
    if args.repeat < 1:
        print(f"usmforce bench: error: --repeat {args.repeat}: need at least 1 run per timing", file=sys.stderr)
        return 2
    if paths.CHECKOUT is None or not (paths.CHECKOUT / "benchmarks" / "__init__.py").is_file():
        raise UsageError("usmforce bench runs from a source checkout: the benchmarks (benchmarks/ beside usmforce/) "
                         "are not installed with the package; clone the repository and run it there")
    if str(paths.CHECKOUT) not in sys.path:
        sys.path.insert(0, str(paths.CHECKOUT))
    if args.against:
        from benchmarks.against import AgainstError, against
        try:
            against(args.against, rounds=max(3, 2 * args.repeat + 1),
                    out=Path(args.out) if args.out else paths.results_dir("bench_against.json"))
        except AgainstError as exc:
            raise UsageError(str(exc)) from None
        return 0
    from benchmarks import run
    run(repeat=args.repeat, out=Path(args.out) if args.out else paths.results_dir("bench.json"))
    return 0


def _parse_value(text: str):
    """A --set value: TOML syntax (numbers, true/false, "strings", [lists]), else the bare text."""
    from usmforce.experiments.scenario import tomllib
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _changes(pairs) -> dict:
    out = {}
    for pair in pairs or []:
        key, eq, value = pair.partition("=")
        if not eq or not key.strip():
            raise UsageError(f"--set {pair!r}: expected KEY=VALUE, e.g. controller.k_1=0.2")
        out[key.strip()] = _parse_value(value.strip())
    return out


def _write_output(csv_path: Path, dest: Path) -> None:
    """The run's time series as CSV (copied) or, for a .mat name, a MATLAB file (scipy.io.savemat):
    one column vector per variable, named like the CSV columns with '.' as '_', and `names`."""
    if dest.suffix.lower() != ".mat":
        import shutil
        shutil.copyfile(csv_path, dest)
        return
    from scipy.io import savemat
    from usmforce.files import read_csv
    names, data = read_csv(csv_path)
    keys = [n.replace(".", "_") for n in names]
    savemat(dest, {**{k: data[:, i:i + 1] for i, k in enumerate(keys)}, "names": names}, oned_as="column")


def _cmd_run(args) -> int:
    from usmforce.api import prepare
    from usmforce.progress import REPORTER
    from usmforce import paths
    from usmforce.experiments.run import run_scenario
    from usmforce.reports.tables import mn
    if args.name is not None:
        paths.check_name(args.name, "--name")
    if args.output_file and Path(args.output_file).is_dir():
        raise UsageError(f"--output-file {args.output_file}: is a folder; give the name of a .csv or .mat file")
    if args.output_file and not Path(args.output_file).absolute().parent.is_dir():
        raise UsageError(f"--output-file {args.output_file}: no folder {Path(args.output_file).absolute().parent}")
    sc = prepare(args.scenario, _changes(args.set), stop_time=args.stop_time, mode=args.mode,
                 step_size=args.step_size, outputs=args.output_variables, name=args.name, flavour=args.flavour)
    o = run_scenario(sc, Path(args.out) if args.out else paths.results_dir(), progress=REPORTER.callback(sc.name),
                     figure=args.figure)
    REPORTER.clear()
    if args.output_file:
        from usmforce.files import named
        with named(args.output_file):
            _write_output(o.folder / "timeseries.csv", Path(args.output_file))
    if o.replaced:
        print(f"usmforce run: note: {o.folder} held an earlier result of {sc.name!r}; replaced it (--name NAME "
              f"or --out FOLDER keeps both)", file=sys.stderr)
    m = o.metrics
    print(f"{sc.name}: {m['verdict']}, e_rms {mn(m['measured']['e_rms'])} mN, e_max {mn(m['measured']['e_max'])} mN "
          f"(true force: {mn(m['true']['e_rms'])} / {mn(m['true']['e_max'])} mN) over "
          f"{sc.metrics_window[0]:g}..{sc.metrics_window[1]:g} s, {sc.stop_time / o.wall:.1f}x real time; "
          f"results in {o.folder}" + (f"; time series also in {args.output_file}" if args.output_file else ""))
    return _verdict_exit(args.command, sc.name, m)


def _verdict_exit(command: str, name: str, m: dict) -> int:
    """Warnings and a verdict other than stable on stderr; exit 1 (EXIT_VERDICT) for such a run, else 0."""
    for w in m.get("warnings", []):
        print(f"usmforce {command}: warning: {name}: {w}", file=sys.stderr)
    if m["verdict"] == "stable":
        return 0
    print(f"usmforce {command}: warning: {name}: verdict {m['verdict']} ({m['verdict_reason']}): the run completed "
          f"(results written) but the loop is not working; exit 1", file=sys.stderr)
    return EXIT_VERDICT


def _cmd_suite(args) -> int:
    from usmforce.progress import REPORTER
    from usmforce.studies.suite import run_suite
    run_suite(args.suite, Path(args.out) if args.out else None, echo=REPORTER, workers=args.workers, show=print,
              flavour=args.flavour)
    return 0


def _cmd_compare(args) -> int:
    from usmforce.progress import REPORTER
    from usmforce.studies.compare import run_compare
    from usmforce.tools.system_cache import use_cached_system
    use_cached_system(REPORTER)   # outside a build: the user's cached one
    d = run_compare(args.controllers, Path(args.out) if args.out else None, gains=args.gains, workers=args.workers,
                    flavour=args.flavour, echo=REPORTER, show=print, ports=_ports(args.ports))
    print(f"results in {d} (table.md, compare.png, compare.toml: the suite it ran)")
    return 0


def _cmd_plot(args) -> int:
    from usmforce.errors import MissingDataError
    from usmforce.experiments.run import plot_run
    from usmforce.studies.suite import plot_suite
    folder = Path(args.folder)
    if (folder / "timeseries.csv").is_file():
        paths = [plot_run(folder, args.format)]
    elif (folder / "summary.json").is_file():
        paths = plot_suite(folder, args.format, args.suite)
    else:
        raise MissingDataError(f"{folder}: neither a run folder (timeseries.csv) nor a suite's results folder "
                               f"(summary.json); e.g. `usmforce plot results/paper` or `usmforce plot results/base`")
    for p in paths:
        print(f"wrote {p}")
    return 0


def _cmd_batch(args) -> int:
    from usmforce.batch.runner import dry_run, run_batch
    from usmforce.progress import REPORTER
    from usmforce.experiments.run import RunError
    if args.dry_run:
        print(dry_run(args.sweep, args.out, flavour=args.flavour))
        return 0
    s = run_batch(args.sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                  echo=REPORTER, flavour=args.flavour, metrics_only=args.metrics_only)
    print(f"{s.done} of {s.total} runs done ({s.ran} now, {s.skipped} before), {s.failed} failed; "
          f"table {s.out / 'batch.md'}")
    if s.not_stable:
        print(f"usmforce batch: warning: {s.not_stable} of {s.done} finished runs are not stable (batch.md's "
              f"verdict column)", file=sys.stderr)
    if s.failed:
        raise RunError(f"{s.failed} of {s.total} runs failed (see {s.out / 'batch.md'} and each run's error.json)")
    return 0


def _cmd_tune(args) -> int:
    from usmforce.progress import REPORTER
    from usmforce.tuning.tune import tune
    tune(args.controller, args.scenario, args.budget, args.out, workers=args.workers, scheduler=args.scheduler,
         seed=args.seed, start_set=args.start, cases=args.cases, echo=REPORTER,
         objective=args.objective, base=args.base, tune_params=args.tune, ports=_ports(args.ports))
    return 0


def _cmd_robust(args) -> int:
    from usmforce.studies.robust import run_robust
    r = run_robust(args.controllers or None, args.cases, args.only, args.workers, args.scheduler,
                   args.out, flavour=args.flavour, gains=args.gains)
    print((r.out / "robust.md").read_text())
    print(f"results in {r.out} (robust.md, robust.json, robust.png)")
    return 0


def _cmd_sensitivity(args) -> int:
    from usmforce.progress import REPORTER
    from usmforce.studies.sensitivity import run_sensitivity
    r = run_sensitivity(args.controllers or None, args.study, args.workers, args.scheduler, args.out,
                        echo=REPORTER, stop_time=args.stop_time, flavour=args.flavour)
    print((r.out / "table.md").read_text())
    print(f"results in {r.out} (table.md, sensitivity.json, sensitivity.png, runs/)")
    return 0


_EXAMPLES = {
    "init": ("Copy the shipped scenario files (the paper's experiments, suites, sweeps, robustness cases,\n"
             "gain sets) into ./scenarios to edit them; runs look in ./scenarios first, then in the shipped ones.\n"
             "Outputs always go to the current folder: fmus/, ssp/, results/.",
             "usmforce init\n  usmforce init --force"),
    "build": ("Build every FMU in both flavours: pythonfmu into fmus/ (SSDs, .ssv sets and the archive in ssp/),\n"
              "native C into fmus/native/ (the same system in ssp/native/) and, as FMI 3.0 FMUs, into fmus/fmi3/\n"
              "(ssp/fmi3/). Two builds of the same sources give byte-identical FMUs.",
              "usmforce build\n  usmforce build --only BCITSMC USMPlant --dest /tmp/fmus"),
    "validate": ("fmpy's validation of every built FMU (or of the files given); exit 1 on any problem.",
                 "usmforce validate\n  usmforce validate fmus/BCITSMC.fmu"),
    "info": ("An FMU's interface: variables, units, causality, defaults, dependencies.", "usmforce info fmus/USMPlant.fmu"),
    "check-controller": ("Check any FMU against the controller interface, in closed loop and on the robustness screen;\n"
                         "exit 1 on a FAIL verdict.", "usmforce check-controller fmus/ITSMC.fmu --json report.json"),
    "new-controller": ("Write a new controller from a template: in a source checkout a law of the project\n"
                       "(controller_fmu/) and its test; from an installed wheel (or with --standalone) a plain\n"
                       "pythonfmu controller and its test into the current folder.",
                       "usmforce new-controller MYPI\n  usmforce new-controller MYPI --standalone"),
    "bench": ("Measure the real-time factor, the FMI overhead, libcosim vs the master, batch scaling, memory.",
              "usmforce bench --repeat 5"),
    "run": ("Run one scenario (TOML) with optional changes; writes timeseries.csv, columns.json (units),\n"
            "metrics.json and provenance.json into OUT/NAME/ (force.png with --figure, or later with\n"
            "`usmforce plot OUT/NAME`) and prints the errors.\n"
            "Progress goes to stderr (drawn only on a terminal); the result line to stdout.",
            "usmforce run scenarios/paper/base.toml --set controller.k_1=0.2 --stop-time 4\n"
            "  usmforce run paper/base --set reference.shape=step --mode jacobi --output-file step.csv"),
    "suite": ("Run a suite (scenarios/suites/NAME.toml), print its tables (mN, the paper's values beside) and\n"
              "write them as OUT/NAME/table.md, with summary.json and one figure per table (table2.png, fig7.png, ...;\n"
              "`usmforce plot OUT/NAME --format svg` draws them again). A suite resumes as a batch does: the same\n"
              "command again runs only the runs not done from the inputs of now (after Ctrl-C, an edited file).",
              "usmforce suite table2 --workers 2\n  usmforce suite paper"),
    "plot": ("Draw the figures again from the files of a results folder: a suite's (one figure per table,\n"
             "laid out as the table) or one run's (force.png: force, error, command; batches and suites draw\n"
             "no per-run figure).", "usmforce plot results/paper --format pdf\n  usmforce plot results/batch/layers/runs/<id>"),
    "batch": ("Run a sweep (base scenario x axes) in parallel; resumable: runs already done are kept.",
              "usmforce batch scenarios/sweeps/layers.toml --dry-run\n"
              "  usmforce batch scenarios/sweeps/layers.toml --workers 2"),
    "tune": ("Tune a controller's gains with a fixed budget of evaluations (differential evolution) -> .ssv.",
             "usmforce tune ITSMC --scenario training/scurve_0.75Hz --budget 200"),
    "compare": ("Controllers side by side on the paper's Table II scenarios (three frequencies, both master orders,\n"
                "five noise seeds), beside the paper's numbers: OUT/compare/table.md, compare.png, and compare.toml,\n"
                "the suite it ran (registered laws with the paper gain set unless --gains defaults).",
                "usmforce compare BCITSMC ITSMC ../ForcePI.fmu --workers 2"),
    "robust": ("Every controller over the perturbation set in both master orders: verdicts, heat-map, JSON.",
               "usmforce robust BCITSMC ITSMC --workers 2"),
    "sensitivity": ("Each plant feature switched on alone on the ideal plant and scaled (scenarios/sensitivity/\n"
                    "features.toml), every law with its default gains, both master orders: table, figure, JSON.",
                    "usmforce sensitivity\n  usmforce sensitivity BCITSMC PIDC --study my_features.toml"),
}


#: What an interrupted command keeps, and how to go on (docs/errors.md).
_AFTER_INTERRUPT = {
    "batch": "; finished runs are kept (runs/<id>/); the same command again resumes: it skips the runs already done",
    "robust": "; finished runs are kept (runs/<id>/); the same command again resumes: it skips the runs already done",
    "tune": "; nothing of this search is kept; the same command starts it again",
    "suite": "; finished runs are kept in their folders; the same command again resumes: it skips the runs already done",
    "compare": "; finished runs are kept in OUT/compare/; the same command again resumes: it skips the runs already done",
    "run": "; nothing of this run is written (an earlier result in its folder is kept)",
}


def _sub(sub, name, help, common):
    desc, example = _EXAMPLES[name]
    return sub.add_parser(name, help=help, description=desc, epilog=f"example:\n  {example}",
                          formatter_class=argparse.RawDescriptionHelpFormatter, parents=[common])


def _flavour_option(p, help="the FMUs: python (pythonfmu, ./ssp), native (C, ./ssp/native), auto (native when "
                                 "built); the same numbers either way (default: auto)") -> None:
    p.add_argument("--flavour", choices=["auto", "python", "native"], default="auto", help=help)


def _cluster_options(p) -> None:
    """--workers and --scheduler of the commands that run their runs in parallel (usmforce.batch)."""
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", help="address of a dask.distributed scheduler, e.g. tcp://host:8786")


def _wait_option(p) -> None:
    """--wait of the commands that write a results folder (usmforce.files.results_lock)."""
    p.add_argument("--wait", action="store_true", help="wait for another process writing the same results to finish, "
                                                        "instead of refusing (docs/errors.md, locks)")


def _verbosity_options(parser, default):
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity", default=default,
                   help="only warnings and errors on stderr (no progress)")
    g.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity", default=default,
                   help="also debug messages, among them the FMUs' own log messages")


def build_parser() -> argparse.ArgumentParser:
    from usmforce.version import __version__
    parser = argparse.ArgumentParser(prog="usmforce", description=__doc__ + " Exit codes: 0 ok, 1 a check found a "
                                     "problem, 2 usage or input error, 3 a run failed, 4 internal error.")
    parser.add_argument("--version", action="version", version=f"usmforce {__version__}")
    _verbosity_options(parser, 0)
    common = argparse.ArgumentParser(add_help=False)
    _verbosity_options(common, argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _sub(sub, "init", "copy the shipped scenarios into ./scenarios (to edit them)", common)
    p.add_argument("--force", action="store_true", help="overwrite files that exist already")
    p.set_defaults(func=_cmd_init)
    p = _sub(sub, "build", "build every FMU into fmus/", common)
    p.add_argument("--dest", help="folder of the FMUs (default: ./fmus; the SSP goes to ./ssp)")
    p.add_argument("--only", nargs="*", help="model names to build (default: all)")
    p.add_argument("--flavour", choices=["both", "python", "native"], default="both",
                   help="python: the pythonfmu FMUs (fmus/, ssp/usmforce.ssp); native: the C FMUs (fmus/native/, "
                        "ssp/native/usmforce.ssp, FMI 3.0: fmus/fmi3/, ssp/fmi3/; needs a C compiler); both (default)")
    p.set_defaults(func=_cmd_build)
    p = _sub(sub, "validate", "run fmpy's validation on every built FMU; non-zero exit on any problem", common)
    p.add_argument("fmus", nargs="*", help="FMU files (default: fmus/*.fmu)")
    p.set_defaults(func=_cmd_validate)
    p = _sub(sub, "info", "list an FMU's interface: variables, units, causality, defaults", common)
    p.add_argument("fmu")
    p.set_defaults(func=_cmd_info)
    p = _sub(sub, "check-controller", "check any FMU against the controller interface and in closed loop", common)
    p.add_argument("fmu")
    p.add_argument("--scenario", help="closed-loop scenario (default: scenarios/check/standard.toml)")
    p.add_argument("--parameter-set", help="an .ssv applied to the controller FMU (e.g. a gain set to check)")
    p.add_argument("--ports", nargs="+", metavar="ROLE=NAME",
                   help="the FMU's own names of the interface variables, e.g. x=In1 f=In2 f_ref=In3 u=Out1 "
                        "(the others keep their names); values in the FMU's declared units are converted, for an "
                        "FMU that declares none name them: f='In2 [mN]'"),
    p.add_argument("--full", action="store_true", help="every case of the robustness suite, not the short screen")
    p.add_argument("--json", help="also write the report as JSON to this file")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    _flavour_option(p)
    p.set_defaults(func=_cmd_check_controller)
    p = _sub(sub, "new-controller", "write a new controller law and its test from the template", common)
    p.add_argument("name", help="model name of the new controller FMU, e.g. MYPI")
    p.add_argument("--standalone", action="store_true",
                   help="write a plain pythonfmu controller and its test into the current folder (the default "
                        "outside a source checkout)")
    p.set_defaults(func=_cmd_new_controller)
    p = _sub(sub, "bench", "measure real-time factor, FMI overhead, libcosim ratio, batch scaling, memory", common)
    p.add_argument("--repeat", type=int, default=3, help="timings are the best of this many runs")
    p.add_argument("--out", help="JSON report (default: ./results/bench.json; with --against ./results/bench_against.json)")
    p.add_argument("--against", metavar="REF",
                   help="instead: every route side by side with REF (a commit, tag or branch of this checkout's git, "
                        "built in a temporary worktree), 2 x --repeat + 1 alternating rounds, the ratios now / REF")
    p.set_defaults(func=_cmd_bench)
    p = _sub(sub, "run", "run one scenario (TOML); writes CSV, metrics.json, provenance and plots", common)
    p.add_argument("scenario", help="scenario file, or a name under scenarios/")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="change a value (repeatable): controller.k_1=0.2, reference.shape=step, plant.seed=3, "
                        "variant=ITSMC, parameter_sets.plant=membrane_2layer; values in TOML syntax or bare words")
    p.add_argument("--stop-time", type=float, help="run length [s]; the metrics window's end follows it")
    p.add_argument("--step-size", type=float, help="communication step [s] (default: the scenario's, 1 ms)")
    p.add_argument("--mode", choices=["gauss-seidel", "jacobi"], help="override the scenario's master mode")
    p.add_argument("--output-variables", nargs="+", metavar="COMPONENT.OUTPUT",
                   help="columns to record besides those the metrics need (default: every output)")
    p.add_argument("--output-file", help="also write the time series to this file: FMPy-style CSV, or a "
                                          "MATLAB .mat (one vector per column, '.' written '_')")
    p.add_argument("--name", help="the run's name, i.e. its folder under --out (default: the scenario's)")
    p.add_argument("--figure", action="store_true",
                   help="also draw force.png (force, error, command; matplotlib costs several times the run itself)")
    p.add_argument("--out", help="results folder (default: results/)")
    _flavour_option(p, "the FMUs: python (pythonfmu, ./ssp), native (C, ./ssp/native), auto (native when built, "
                       "unless the scenario names its system or flavour); the same numbers either way (default: auto)")
    _wait_option(p)
    p.set_defaults(func=_cmd_run)
    p = _sub(sub, "suite", "run a suite (scenarios/suites/NAME.toml) and print the table beside the paper's", common)
    p.add_argument("suite", help="suite name (table1, table2, table3, fig7, paper) or file")
    p.add_argument("--out", help="results folder (default: results/)")
    p.add_argument("--workers", type=_positive_int,
                   help="run the runs in this many local worker processes (default: one per core)")
    _flavour_option(p)
    _wait_option(p)
    p.set_defaults(func=_cmd_suite)
    p = _sub(sub, "compare", "controllers (registered laws and/or controller FMUs) side by side on the Table II "
                             "scenarios, beside the paper's numbers: table and figure", common)
    p.add_argument("controllers", nargs="+", help="registered laws (BCITSMC, ...) and/or controller FMU files")
    p.add_argument("--gains", choices=["paper", "defaults"], default="paper",
                   help="the registered laws' gains: the paper set (scenarios/tuned/paper/, as make run; default) or "
                        "the FMUs' defaults; an FMU from elsewhere runs with its own")
    p.add_argument("--out", help="results folder (default: results/; the comparison goes to OUT/compare/)")
    p.add_argument("--ports", nargs="+", metavar="ROLE=NAME",
                   help="the controller FMUs' own names (and units) of x, f, f_ref, u, as check-controller --ports; "
                        "applied to every FMU named")
    p.add_argument("--workers", type=_positive_int, help="local worker processes (default: one per core)")
    _flavour_option(p)
    _wait_option(p)
    p.set_defaults(func=_cmd_compare)
    p = _sub(sub, "plot", "draw the figures of a suite's results folder or a run folder again (PNG, SVG, PDF)", common)
    p.add_argument("folder", help="a suite's results folder (results/paper) or a run's (results/base)")
    p.add_argument("--format", choices=["png", "svg", "pdf"], default="png", help="image format (default png)")
    p.add_argument("--suite", help="the suite file or name, when the folder is not named after it")
    p.set_defaults(func=_cmd_plot)
    p = _sub(sub, "batch", "run a sweep (TOML: base scenario x axes) in parallel; resumable", common)
    p.add_argument("sweep", help="sweep file (scenarios/sweeps/*.toml)")
    p.add_argument("--out", help="results folder (default: results/batch/<sweep name>/)")
    _cluster_options(p)
    p.add_argument("--dry-run", action="store_true", help="list the runs, their ids and status; run nothing")
    _flavour_option(p)
    p.add_argument("--metrics-only", action="store_true",
                   help="each run keeps metrics.json, provenance.json and run.json only (no timeseries.csv, no "
                        "force.png): for large batches")
    _wait_option(p)
    p.set_defaults(func=_cmd_batch)
    p = _sub(sub, "tune", "tune a controller's gains (differential evolution, fixed budget) -> .ssv", common)
    p.add_argument("controller", help="a registered controller (controller_fmu.LAWS), e.g. BCITSMC, or a controller "
                                      "FMU's path (then --tune names its parameters to search)")
    p.add_argument("--tune", nargs="+", metavar="NAME[=LO:HI[:log|lin]]",
                   help="a controller FMU's parameters to search, with their bounds (default: the FMU's min and max)")
    p.add_argument("--ports", nargs="+", metavar="ROLE=NAME", help="a controller FMU's own names of x, f, f_ref, u")
    p.add_argument("--objective", choices=["robust", "constrained", "nominal"],
                   help="robust: the worst case over the training cases (default without --scenario); constrained: "
                        "the nominal case's e_rms, 0.1 N per failing case (the paper gain sets); nominal: one "
                        "scenario's e_rms (default with --scenario); docs/tuning.md")
    p.add_argument("--cases", help="training case set of the robust and constrained objectives (default: "
                                    "scenarios/training/robust.toml, constrained.toml)")
    p.add_argument("--scenario", help="nominal objective: one training scenario (file, or name under scenarios/)")
    p.add_argument("--base", help="robust, constrained: the training scenario the cases apply to instead of the case "
                                  "set's base (e.g. training/scurve_0.75Hz_calibrated.toml: another plant)")
    p.add_argument("--budget", type=int, required=True, help="number of evaluations (>= 10); robust: each is "
                                                             "one simulation per training run")
    p.add_argument("--out", help="tuned parameter set (default: results/tuned/CONTROLLER.ssv)")
    _cluster_options(p)
    p.add_argument("--seed", type=int, default=1, help="optimiser seed (default 1)")
    p.add_argument("--start", nargs="+", help="controller parameter set(s) with the starting gains (e.g. "
                                               "BCITSMC_design; default: the law's table); more than one: the "
                                               "others seed further members of the initial population")
    _wait_option(p)
    p.set_defaults(func=_cmd_tune)
    p = _sub(sub, "robust", "every controller over the perturbation set, both master orders: verdict table, "
                            "heat-map, JSON", common)
    p.add_argument("controllers", nargs="*", help="registered laws or controller FMU files (default: every law)")
    p.add_argument("--cases", help="perturbation set (default: scenarios/robust/cases.toml)")
    p.add_argument("--only", nargs="+", metavar="CASE", help="run only these case ids")
    _cluster_options(p)
    p.add_argument("--gains", help="a named gain set for the registered laws: scenarios/tuned/GAINS/<LAW>.ssv (e.g. "
                                    "paper; default: the FMUs' own gains)")
    p.add_argument("--out", help="results folder (default: results/robust/native/ (fmu/ for the pythonfmu FMUs), native_GAINS/ with --gains)")
    _flavour_option(p)
    _wait_option(p)
    p.set_defaults(func=_cmd_robust)
    p = _sub(sub, "sensitivity", "each plant feature alone and scaled against every law's errors, both master "
                                 "orders: table, figure, JSON", common)
    p.add_argument("controllers", nargs="*", help="registered laws or controller FMU files (default: every law)")
    p.add_argument("--study", help="study definition (default: scenarios/sensitivity/features.toml)")
    _cluster_options(p)
    p.add_argument("--stop-time", type=float, help="shorten every run [s] (the metrics window follows)")
    p.add_argument("--out", help="results folder (default: results/sensitivity/)")
    _flavour_option(p)
    _wait_option(p)
    p.set_defaults(func=_cmd_sensitivity)
    return parser


#: the longest error line: a message echoing a huge value (a 1 MB list, name or key) is cut in its middle
MAX_LINE = 2000


def _line(message: str) -> str:
    """An error message as one line of at most about MAX_LINE characters (its start and end kept)."""
    text = " ".join(message.split("\n"))
    if len(text) <= MAX_LINE:
        return text
    return f"{text[:MAX_LINE - 500]} ... ({len(text) - MAX_LINE + 100} characters left out) ... {text[-400:]}"


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from usmforce.progress import LOG, REPORTER, configure
    configure(args.verbosity)
    from usmforce.files import WAIT
    WAIT["on"] = getattr(args, "wait", False)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        REPORTER.clear()
        print(f"\nusmforce {args.command}: interrupted{_AFTER_INTERRUPT.get(args.command, '')}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `usmforce info X.fmu | head`
        sys.stderr.close()
        return 0
    except (UsmforceError, ParameterError) as exc:  # every error reported to the user (usmforce.errors)
        REPORTER.clear()
        print(f"usmforce {args.command}: error: {_line(str(exc))}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_USAGE)
    except Exception as exc:  # the machine's I/O answer (disk full, no permission), else a bug
        REPORTER.clear()
        io_message = environment_error(exc)
        if io_message is not None:
            print(f"usmforce {args.command}: error: {io_message}", file=sys.stderr)
            return EXIT_FAILED
        if args.verbosity >= 1:
            LOG.exception("traceback of the internal error")
        msg = " ".join(str(exc).split())
        print(f"usmforce {args.command}: internal error (a bug; -v shows the traceback): "
              f"{type(exc).__name__}: {msg}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
