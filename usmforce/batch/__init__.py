"""Scripted batches: sweeps over scenario keys, run in parallel, resumable.

Modules: `sweep` (sweep files -> runs), `bundle` (the files shipped to the workers), `tasks` (one run in
a worker through the FMUs), `executors` (local processes, dask), `results` (the results folder and
its tables), `runner` (the batch: what to run, writing each result as it arrives).

A sweep file (TOML) names a base scenario and the axes to vary; the runs are the product of the
axes. Keys of a sweep file:

| key         | meaning                                                                           |
|-------------|-----------------------------------------------------------------------------------|
| base        | path of the base scenario (relative to the sweep file, like a scenario's `base`)  |
| description | free text                                                                         |
| [axes]      | dotted scenario key -> values (see below); at least one axis                      |

An axis key is a scenario key in dotted form: "variant", "stop_time", "reference.frequency",
"plant.k_e", "controller.k_1", "parameter_sets.plant" (a value is one .ssv name, or a list of
them), ... Its values are one of
- a list: `"reference.frequency" = [0.25, 0.5, 1.0]`;
- a range: `"plant.k_e" = {start = 500.0, stop = 2000.0, num = 4}` (inclusive; `scale = "log"`
  for geometric spacing);
- random samples: `"plant.seed" = {random = "uniform", low = 1, high = 1000, n = 5, seed = 7}`
  (`"loguniform"` too; numpy's default_rng(seed), so the same file gives the same samples);
- a list of tables, each a scenario overlay with an `id` (the axis value in ids, tables and
  plots), for settings that go together: `setup = [{id = "PIDC_tuned", variant = "PIDC",
  parameter_sets = {controller = ["../tuned/nominal/PIDC.ssv"]}}, ...]`; the axis key is then a label.
Paths in axis values (.ssv files, system, controller_fmu) are relative to the sweep file.

Every run's scenario is the base merged with the run's axis values, checked by
usmforce.experiments.scenario.from_dict before anything runs. Its id is a readable prefix of the axis values
plus the first 10 hex digits of the sha256 of the canonical JSON of {axis: value}: the same
parameters always give the same id, in any order of the axes.

Results (`--out`, default results/batch/<sweep name>/):

    runs/<id>/          timeseries.csv, metrics.json (and force.png with the fmu engine), run.json
    runs/<id>.failed/   error.json (+ the rows computed before the failure), run.json
    batch.csv, batch.md every run of the sweep: its axis values, status, metrics or error
    sweep_<axis>.png    e_rms and e_max vs each swept axis, one line per controller

A run is done iff `runs/<id>/metrics.json` exists and is whole (results.damaged); running the same sweep again runs only the
runs that are not done (failed ones are retried). Every finished run is written by the client,
atomically (temporary folder, then rename), as soon as its result arrives, so an interrupted
batch (Ctrl-C, a killed worker, a killed client) loses only the runs in flight. `run.json`
records the run's inputs (axis values, scenario table, the sha256 of every file it reads); a finished
run whose record differs from its inputs now (an edited .ssv, SSD or base scenario, a rebuilt FMU) or
that has no record is computed again, with a line saying how many and why (results.status).

Execution. Local (default): `concurrent.futures.ProcessPoolExecutor`, one worker process per
core (`--workers N`). Chosen over a dask LocalCluster for the default because it starts in
well under a second, needs no scheduler/nanny processes, and its workers die with the client;
dask.distributed (`--scheduler ADDRESS`) runs the same tasks on an existing cluster. Every run is
resolved once on the client (sweep.planned: the check of every run before anything runs); the FMUs
its plan names are zipped once into a bundle; local workers receive it once each (pool
initializer), dask workers through one broadcast `client.scatter`. Each worker process extracts
it once into a temporary folder and then runs its plans one at a time, without the SSP: pythonfmu
puts every FMU's Python into the process's one interpreter (several threads per dask worker are
serialised by a lock: start workers with `--nthreads 1`); a worker keeps its instances of the
project's native FMUs between runs (usmforce.fmi.fmu.release). Workers write nothing where the client reads: results (files
included) travel back to the client, so the cluster needs no shared file system.
"""
from usmforce.errors import EXIT_USAGE, UsmforceError


class BatchError(UsmforceError, RuntimeError):
    """A batch cannot go on (inconsistent results folder, cluster unreachable, ...)."""

    exit_code = EXIT_USAGE
