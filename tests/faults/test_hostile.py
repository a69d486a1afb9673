"""The hostile scenario collection (issue 33): inputs that try to make the host lose or mix a user's results.

- names that leave their folder (an absolute path, `..`, an empty name) as a scenario's `name`, a suite run's
  `id`, `--name` or a Scenario built in Python: refused with exit 2 naming the key, nothing written outside
  `--out`, a folder already at that place untouched;
- a folder of the user's (or a link) with a run's name: never replaced or removed (only folders holding the
  project's marker file are);
- inputs edited between a partial batch and its resume (an .ssv's k_e, the SSD, a rebuilt FMU, a deleted
  run.json): the runs computed from other inputs are computed again, and say so; the resumed batch equals a
  fresh batch on the edited inputs;
- concurrent writers on one results folder: the second is refused naming the holder's pid and host, the first
  one's results are whole;
- FIFOs, devices and TOML bombs (huge, deep, dotted) in every file a command reads: one line naming the file,
  in seconds, never a hang or exit 4.

Every refusal is checked against what is on disk afterwards (a sentinel file, the earlier result byte for
byte), not only the exit code.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from faultkit import BASE, ROOT, cli, one_clear_line, small_tmpfs
from usmforce.cli import main

NATIVE = ROOT / "ssp" / "native"


def _short(folder: Path, name: str = "short", body: str = "", stop: float = 0.2) -> Path:
    p = folder / f"{name}.toml"
    p.write_text(f'base = "{BASE}"\nstop_time = {stop}\nmetrics_window = [0.0, {stop}]\n{body}\n')
    return p


def _tree(folder: Path) -> dict:
    """Every file below `folder` -> its bytes (what a refusal must leave as it was; the lock files aside)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.endswith(".lock")}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """A results folder res/ holding a good run 'kept', and a folder of the user's beside it with a sentinel."""
    d = tmp_path_factory.mktemp("hostile")
    assert main(["run", str(_short(d, "kept")), "--out", str(d / "res")]) == 0
    mine = d / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("three years of work\n")
    return d


# -- names ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,why", [
    ("{mine}", "contains a path separator"), ("../mine", "contains a path separator"), ("", "is empty"),
    (".", "is not a folder name of its own"), ("..", "is not a folder name of its own"),
    ("a\\\\b", "contains a path separator"), (".kept.partial", "starts with '.'"), ("kept.failed", "ends in '.failed'"),
    ("x" * 129, "is longer than 128 bytes"), ("tab\\there", "contains a control character"),
])
def test_a_scenario_name_that_is_not_a_name_is_refused_naming_the_key(earlier, capsys, name, why):
    """Before: `name = "/abs/dir"` wrote the run over /abs/dir (renamed away and deleted, exit 0), `--name ""`
    moved the whole --out away."""
    d = earlier
    name = name.format(mine=d / "mine")
    before, mine = _tree(d / "res"), _tree(d / "mine")
    sc = _short(d, "named", f'name = "{name}"')
    assert main(["run", str(sc), "--out", str(d / "res")]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert f"{sc}: key 'name': " in err and why in err, err
    assert len(err) < 400                                           # a 129-character name is shortened
    name = name.replace("\\\\", "\\").replace("\\t", "\t")
    assert main(["run", str(_short(d, "plain")), "--out", str(d / "res"), "--name", name]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert "--name: " in err and why in err, err
    assert _tree(d / "res") == before and _tree(d / "mine") == mine   # nothing written, nothing removed
    assert sorted(p.name for p in d.iterdir() if p.suffix != ".toml" and not p.name.endswith(".lock")) == ["mine", "res"]


def test_a_suite_run_id_that_is_not_a_name_is_refused_naming_the_run(earlier, capsys):
    d = earlier
    suite = d / "evil_suite.toml"
    suite.write_text(f'title = "evil"\nbase = "{BASE}"\n[[runs]]\nid = "fine"\nstop_time = 0.2\n'
                     f'metrics_window = [0.0, 0.2]\n[[runs]]\nid = "{d / "mine"}"\nstop_time = 0.2\n')
    mine = _tree(d / "mine")
    assert main(["suite", str(suite), "--out", str(d / "suite_res")]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert f"{suite}: runs[1]: key 'id': " in err and "contains a path separator" in err, err
    assert _tree(d / "mine") == mine and not (d / "suite_res").exists()


def test_a_scenario_built_in_python_cannot_write_outside_its_folder(earlier):
    """The names are checked where the folder is written too: a Scenario whose name was set in Python."""
    import usmforce
    from usmforce.experiments.run import run_scenario
    from usmforce.experiments.scenario import load
    d = earlier
    sc = load(_short(d, "py"))
    sc.name = str(d / "mine")
    mine = _tree(d / "mine")
    with pytest.raises(usmforce.ScenarioError, match="key 'name'.*contains a path separator"):
        run_scenario(sc, d / "res")
    with pytest.raises(usmforce.ScenarioError, match="name: '../mine' is not a usable name"):
        usmforce.simulate(_short(d, "py"), name="../mine", out=d / "res")
    from usmforce.errors import ResultsFolderError
    with pytest.raises(ResultsFolderError, match="usmforce did not write"):      # docs/api.md's simulate: Raises
        usmforce.simulate(_short(d, "py"), name="mine", out=d)
    assert _tree(d / "mine") == mine


# -- a folder the project did not write ---------------------------------------------------------------
def test_a_folder_of_the_user_with_a_runs_name_is_never_replaced(earlier, capsys):
    """Before: any folder at <out>/<name> was renamed to .<name>.old and deleted after the run."""
    d = earlier
    res = d / "res"
    (res / "thesis").mkdir()
    (res / "thesis" / "chapter1.tex").write_text("do not delete\n")
    (res / "linked").symlink_to(d / "mine")
    before, mine = _tree(res), _tree(d / "mine")
    for name in ("thesis", "linked"):
        assert main(["run", str(_short(d, "plain")), "--out", str(res), "--name", name]) == 2
        err = one_clear_line(capsys.readouterr().err)
        assert f"{res / name}: a " in err and "usmforce did not write" in err and "neither replaced nor removed" in err
    assert _tree(res) == before and _tree(d / "mine") == mine
    assert not [p for p in res.iterdir() if ".partial" in p.name or p.name.endswith(".old")]


def test_replace_and_remove_refuse_a_folder_without_the_marker(tmp_path):
    from usmforce.errors import ResultsFolderError
    from usmforce.files import MARKER, partial_folder, remove_folder, replace_folder, write_folder
    foreign = tmp_path / "data"
    foreign.mkdir()
    (foreign / "f.txt").write_text("mine\n")
    tmp = partial_folder(tmp_path, "data")
    with pytest.raises(ResultsFolderError, match="usmforce did not write"):
        replace_folder(tmp, foreign)
    with pytest.raises(ResultsFolderError, match="usmforce did not write"):
        remove_folder(foreign)
    with pytest.raises(ResultsFolderError, match="usmforce did not write"):
        write_folder(tmp_path, "data", {"x": b"1"})
    assert (foreign / "f.txt").read_text() == "mine\n" and tmp.is_dir()
    # a folder the project wrote is replaced, whole
    written = write_folder(tmp_path, "run", {"a": b"1"})
    assert (written / MARKER).is_file()
    write_folder(tmp_path, "run", {"b": b"2"})
    assert sorted(p.name for p in written.iterdir()) == sorted([MARKER, "b"])
    # ... but not while a folder of someone else's sits where the replace moves it (its hidden .NAME.old)
    (tmp_path / ".run.old").mkdir()
    (tmp_path / ".run.old" / "f.txt").write_text("mine\n")
    with pytest.raises(ResultsFolderError, match=r"\.run\.old: a folder that usmforce did not write"):
        write_folder(tmp_path, "run", {"c": b"3"})
    assert (tmp_path / ".run.old" / "f.txt").read_text() == "mine\n" and (written / "b").read_bytes() == b"2"


def test_partial_folders_are_unique_per_process_and_call(tmp_path):
    from usmforce.files import partial_folder
    a, b = partial_folder(tmp_path, "x"), partial_folder(tmp_path, "x")
    assert a != b and a.name.startswith(f".x.partial-{os.getpid()}-") and b.name.startswith(f".x.partial-{os.getpid()}-")


# -- resume by content ---------------------------------------------------------------------------------
def _batch_lab(tmp_path: Path) -> tuple:
    """A private copy of the native SSP folder and a 2-run sweep on it (0.3 s runs)."""
    system = tmp_path / "ssp"
    shutil.copytree(NATIVE, system)
    base = _short(tmp_path, "base", f'system = "{system}"', stop=0.3)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'base = "{base.name}"\n[axes]\nvariant = ["BCITSMC", "PIDC"]\n')
    return system, sweep


def _batch(sweep: Path, out: Path, caplog=None):
    from usmforce.batch.runner import run_batch
    return run_batch(sweep, out, workers=1, echo=lambda m: None, plots=False)


def _rows(out: Path) -> dict:
    import csv
    with open(out / "batch.csv") as fh:
        return {r["id"]: (r["status"], r["e_rms"], r["e_max_true"]) for r in csv.DictReader(fh)}


def _edit_k_e(ssv: Path, factor: float) -> None:
    import re
    text = ssv.read_text()
    m = re.search(r'(<ssv:Parameter name="k_e">\s*<ssv:Real value=")([^"]+)"', text)
    ssv.write_text(text[:m.start(2)] + repr(float(m.group(2)) * factor) + text[m.end(2):])


def test_a_resume_recomputes_the_runs_whose_inputs_changed_and_equals_a_fresh_batch(tmp_path, caplog):
    """k_e edited in membrane_1layer.ssv between a partial batch and its resume. Before: the resume kept the finished
    run (k_e 7000) beside the new one (21000) in batch.csv, without a word, exit 0."""
    import logging
    system, sweep = _batch_lab(tmp_path)
    out = tmp_path / "out"
    _batch(sweep, out)
    first = _rows(out)
    partial = sorted(first)[0]
    shutil.rmtree(out / "runs" / partial)                  # a partial batch: one run not done yet
    _edit_k_e(system / "resources" / "membrane_1layer.ssv", 3.0)
    with caplog.at_level(logging.WARNING, logger="usmforce.batch"):
        s = _batch(sweep, out)
    assert (s.ran, s.skipped, s.done) == (2, 0, 2)
    assert "1 finished run was computed from other inputs than now, computed again" in caplog.text
    assert "resources/membrane_1layer.ssv changed (sha256" in caplog.text
    fresh = tmp_path / "fresh"                                 # independent: the edited inputs from scratch
    _batch(sweep, fresh)
    assert _rows(out) == _rows(fresh) != first
    for rid in first:                                          # each run records the inputs it was computed from
        rec = json.loads((out / "runs" / rid / "run.json").read_text())
        assert rec["files"] == json.loads((fresh / "runs" / rid / "run.json").read_text())["files"]


@pytest.mark.parametrize("edit,changed,reruns", [
    ("ssd", "SystemStructure.ssd changed", {"BCITSMC"}),
    ("fmu", "resources/PIDC.fmu changed", {"PIDC"}),
    ("record", "run.json, the record of its inputs, is missing", {"PIDC"}),
])
def test_a_resume_reuses_only_runs_whose_files_are_the_same(tmp_path, caplog, edit, changed, reruns):
    """An edited SSD, a rebuilt FMU, a deleted run.json: those runs run again (and the line says why), the others are
    kept untouched. Before: each was reused."""
    import logging
    system, sweep = _batch_lab(tmp_path)
    out = tmp_path / "out"
    _batch(sweep, out)
    ids = {json.loads((d / "run.json").read_text())["axes"]["variant"]: d.name for d in (out / "runs").iterdir()}
    stamps = {v: (out / "runs" / rid / "metrics.json").stat().st_mtime_ns for v, rid in ids.items()}
    if edit == "ssd":
        ssd = system / "SystemStructure.ssd"
        ssd.write_text(ssd.read_text() + "<!-- edited -->\n")
    elif edit == "fmu":
        fmu = system / "resources" / "PIDC.fmu"
        with zipfile.ZipFile(fmu, "a") as zf:                   # same model, other bytes: a rebuild
            zf.comment = b"rebuilt"
    else:
        (out / "runs" / ids["PIDC"] / "run.json").unlink()
    with caplog.at_level(logging.WARNING, logger="usmforce.batch"):
        s = _batch(sweep, out)
    assert s.ran == len(reruns) and s.done == 2
    assert changed in caplog.text
    for variant, rid in ids.items():
        kept = (out / "runs" / rid / "metrics.json").stat().st_mtime_ns == stamps[variant]
        assert kept == (variant not in reruns), variant


def test_a_dry_run_counts_the_runs_computed_from_other_inputs_as_missing(tmp_path):
    from usmforce.batch.runner import dry_run
    system, sweep = _batch_lab(tmp_path)
    out = tmp_path / "out"
    _batch(sweep, out)
    assert "2 done, 0 failed, 0 missing" in dry_run(sweep, out)
    _edit_k_e(system / "resources" / "membrane_1layer.ssv", 2.0)
    assert "0 done, 0 failed, 2 missing" in dry_run(sweep, out)


# -- concurrent writers ---------------------------------------------------------------------------------
class _Holder:
    """Another process holding a results folder's lock (usmforce.files.results_lock) until closed."""

    def __init__(self, folder: Path, name: str | None):
        code = ("import sys\nfrom usmforce.files import results_lock\n"
                "with results_lock(sys.argv[1], sys.argv[2] or None, 'usmforce holder'):\n"
                "    print('held', flush=True)\n    sys.stdin.read()\n")
        self.proc = subprocess.Popen([sys.executable, "-c", code, str(folder), name or ""], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, cwd=ROOT)
        assert self.proc.stdout.readline().strip() == "held"

    def close(self):
        self.proc.stdin.close()
        assert self.proc.wait(timeout=30) == 0


@pytest.mark.parametrize("writer", ["run", "suite", "batch", "robust", "sensitivity", "tune"])
def test_every_writer_is_refused_while_another_process_writes_its_results(tmp_path, capsys, writer):
    """Before: `run` and `suite` had no lock (two runs of one name: one printed its own e_rms for a folder that held
    the other's; the folder was lost in 2 of 3 tries)."""
    out = tmp_path / "out"
    if writer == "run":
        args, held = ["run", str(_short(tmp_path, "base")), "--name", "same"], (out, "same")
    elif writer == "suite":
        suite = tmp_path / "mysuite.toml"
        suite.write_text(f'title = "t"\nbase = "{BASE}"\n[[runs]]\nid = "one"\nstop_time = 0.2\n'
                         f'metrics_window = [0.0, 0.2]\n')
        args, held = ["suite", str(suite)], (out, "mysuite")
    elif writer == "batch":
        sweep = tmp_path / "sw.toml"
        _short(tmp_path, "base")
        sweep.write_text('base = "base.toml"\n[axes]\nvariant = ["PIDC"]\n')
        args, held = ["batch", str(sweep)], (out, None)
    elif writer == "robust":
        cases = tmp_path / "cases.toml"
        cases.write_text(f'base = "{BASE}"\n[[case]]\nid = "nominal"\nstop_time = 0.2\nmetrics_window = [0.0, 0.2]\n')
        args, held = ["robust", "PIDC", "--cases", str(cases)], (out, None)
    elif writer == "sensitivity":
        args, held = ["sensitivity", "PIDC", "--stop-time", "0.2"], (out, None)
    else:
        args = ["tune", "PIDC", "--scenario", str(_short(tmp_path, "base")), "--budget", "10", "--workers", "1"]
        held = (out, "PIDC")
    args += ["--out", str(out / "PIDC.ssv" if writer == "tune" else out)]
    holder = _Holder(*held)
    try:
        assert main(args) == 2
        err = one_clear_line(capsys.readouterr().err)
        assert f"another process is writing these results (pid {holder.proc.pid} on {socket.gethostname()} " \
               f"(usmforce holder, since " in err, err
        assert not [p for p in out.rglob("*") if not p.name.endswith(".lock")]   # nothing written
    finally:
        holder.close()
    if writer != "sensitivity":                                                # (its whole study: minutes)
        assert main(args) in (0, 1)                                            # released: it runs
    capsys.readouterr()


def test_a_run_waits_for_no_run_of_another_name_and_a_batch_for_none_in_its_folder(tmp_path, capsys):
    """The lock of a run is its name's: other names in the same --out go on; a batch or suite writing the whole
    folder excludes them."""
    out = tmp_path / "out"
    holder = _Holder(out, "other")
    try:
        assert main(["run", str(_short(tmp_path, "base")), "--out", str(out), "--name", "mine"]) == 0
        capsys.readouterr()
    finally:
        holder.close()
    holder = _Holder(out, None)
    try:
        assert main(["run", str(_short(tmp_path, "base")), "--out", str(out), "--name", "mine"]) == 2
        assert f"{out}: another process is writing these results (pid {holder.proc.pid}" in capsys.readouterr().err
    finally:
        holder.close()


def test_two_runs_of_one_name_at_once_never_mix(tmp_path):
    """Two `usmforce run` with the same --out and --name started together: each either finishes (its printed
    e_rms is the one in its folder's metrics, the folder is whole) or is refused naming the other's pid."""
    fast = _short(tmp_path, "fast", 'variant = "PIDC"\n[reference]\nfrequency = 1.0', stop=1.0)
    slow = _short(tmp_path, "slow", 'variant = "BCITSMC"', stop=2.0)
    out = tmp_path / "out"
    env = dict(os.environ, TMPDIR=str(tmp_path))
    procs = [subprocess.Popen([sys.executable, "-m", "usmforce.cli", "run", str(sc), "--out", str(out), "--name",
                               "race", "--flavour", "python"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=ROOT, env=env) for sc in (slow, fast)]
    done = [(p.pid, *p.communicate(timeout=300), p.returncode) for p in procs]
    codes = sorted(rc for *_, rc in done)
    assert codes in ([0, 0], [0, 2]), done
    by_pid = {pid: rc for pid, _, _, rc in done}
    for pid, so, se, rc in done:
        if rc == 2:
            other = next(p for p in by_pid if p != pid)
            assert by_pid[other] == 0 and f"(pid {other} on {socket.gethostname()} (usmforce run race" in se, se
    # the folder is whole and one run's: its rows, its metrics, the numbers that run printed
    from usmforce.files import read_csv
    from usmforce.reports.tables import mn
    metrics = json.loads((out / "race" / "metrics.json").read_text())
    names, data = read_csv(out / "race" / "timeseries.csv")
    which = {2.0: 0, 1.0: 1}[metrics["stop_time"]]                 # slow (BCITSMC, 2 s) or fast (PIDC, 1 s)
    assert data[-1, 0] == metrics["stop_time"] and metrics["variant"] == ("BCITSMC", "PIDC")[which]
    assert done[which][3] == 0 and f"e_rms {mn(metrics['measured']['e_rms'])} mN" in done[which][1]
    assert not [p.name for p in out.iterdir() if ".partial" in p.name or p.name.endswith(".old")]


# -- FIFOs, devices, links: only regular files are read ------------------------------------------------
@pytest.mark.parametrize("where,kind", [(w, k) for w in ("base", "controller_fmu", "parameter_set", "ssd_binding",
                                                           "system") for k in ("fifo", "device")
                                         if (w, k) != ("parameter_set", "device")])   # a device has no .ssv name
def test_a_fifo_or_device_in_place_of_a_file_is_named_and_never_read(tmp_path, where, kind):
    """Before: a FIFO `base` blocked for ever (opened before its fstat), a FIFO or device as controller_fmu or .ssv
    was 'no such file'."""
    bad = tmp_path / "bad"
    if kind == "fifo":
        os.mkfifo(bad)
    else:
        bad = Path("/dev/zero")
    body = {"base": f'base = "{bad}"', "controller_fmu": f'controller_fmu = "{bad}"',
            "parameter_set": f'[parameter_sets]\nplant = ["{bad}.ssv"]', "ssd_binding": 'system = "ssp"',
            "system": f'system = "{bad}"'}[where]
    if where == "parameter_set":
        os.mkfifo(f"{bad}.ssv")
    if where == "ssd_binding":       # the SSD binds a FIFO (a device) as its plant's .ssv
        shutil.copytree(NATIVE, tmp_path / "ssp", ignore=shutil.ignore_patterns("plant_nominal.ssv"))
        (tmp_path / "ssp" / "resources" / "plant_nominal.ssv").symlink_to(bad)
    sc = _short(tmp_path, "s", body)
    if where == "base":
        sc.write_text(f'{body}\nstop_time = 0.2\n')
    p = cli("run", sc, "--out", tmp_path / "res", tmpdir=tmp_path / "tmp", timeout=120)
    assert p.returncode == 2, p.stderr
    err = one_clear_line(p.stderr)
    what = "a FIFO" if kind == "fifo" else "a device"
    assert f"not a regular file ({what})" in err, err
    named = {"parameter_set": f"{bad}.ssv", "ssd_binding": "plant_nominal.ssv"}.get(where, str(bad))
    assert named in err, err
    assert not (tmp_path / "res" / "s").exists()                  # no result (a refused run's error.json only)


def test_a_loop_of_symbolic_links_as_base_is_an_input_error(tmp_path, capsys):
    """Before: RuntimeError 'Symlink loop', exit 4."""
    (tmp_path / "a.toml").symlink_to(tmp_path / "b.toml")
    (tmp_path / "b.toml").symlink_to(tmp_path / "a.toml")
    sc = _short(tmp_path, "s")
    sc.write_text(f'base = "a.toml"\nstop_time = 0.2\n')
    assert main(["run", str(sc), "--out", str(tmp_path / "res")]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert f"{tmp_path / 'a.toml'}: a loop of symbolic links" in err, err


# -- TOML bombs and huge sweeps --------------------------------------------------------------------------
@pytest.mark.parametrize("case,text,needle", [
    ("dotted_header", "[" + ".".join(["a"] * 300_000) + "]\n", "nested too deeply to read (300000 levels"),
    ("dotted_key", ".".join(["k"] * 200_000) + " = 1\n", "nested too deeply to read (199999 levels"),
    ("nested_tables", "a = " + "{b = " * 20_000 + "1" + "}" * 20_000 + "\n", "nested too deeply to read (20000 levels"),
    ("nested_arrays", "a = " + "[" * 20_000 + "]" * 20_000 + "\n", "nested too deeply to read (20000 levels"),
])
@pytest.mark.parametrize("command", ["run", "batch", "suite"])
def test_toml_bombs_are_refused_before_parsing(tmp_path, case, text, needle, command):
    """Before: a 600 KB dotted table header parsed for more than 2 minutes (tomllib is quadratic in it), 20,000
    levels ended in RecursionError, exit 4. Refused before tomllib sees them, in every kind of file."""
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    p = cli(command, f, "--out", tmp_path / "res", tmpdir=tmp_path / "tmp", timeout=120)
    assert p.returncode == 2, p.stderr
    err = one_clear_line(p.stderr)
    assert f"{f}: {needle} of tables, arrays or dotted keys; at most 32)" in err, err


def test_the_depth_bound_counts_no_less_than_tomllib_nests(tmp_path):
    """toml_depth against tomllib's own nesting (an independent count) on the shipped files and on nested
    values: it never says less (so nothing deeper than MAX_DEPTH reaches the parser)."""
    import tomllib
    from usmforce.experiments.scenario import toml_depth

    def nesting(v):
        if isinstance(v, dict):
            return 1 + max(map(nesting, v.values()), default=0)
        if isinstance(v, list):
            return 1 + max(map(nesting, v), default=0)
        return 0

    texts = [p.read_text() for p in (ROOT / "scenarios").rglob("*.toml")]
    texts += ['a = "[[[{{{..."\nb = \'x.y\'\n', 'a.b.c = [[1, {d.e = 2}]]\n', '[x.y]\n"q.r".s = """\n[[[\n"""\n']
    for text in texts:
        assert toml_depth(text) >= nesting(tomllib.loads(text)) - 1, text


def test_a_sweep_of_a_billion_runs_is_counted_and_refused_not_enumerated(tmp_path):
    """3 axes x 1000 values (27 kB): before, `--dry-run` enumerated them (690 MB after 2 min, growing)."""
    values = "[" + ", ".join(repr(1000.0 + i) for i in range(1000)) + "]"
    sweep = tmp_path / "huge.toml"
    sweep.write_text(f'base = "{BASE}"\n[axes]\n"plant.k_e" = {values}\n"plant.F_c" = {values}\n'
                     f'"reference.frequency" = {values}\n')
    p = cli("batch", sweep, "--dry-run", tmpdir=tmp_path / "tmp", timeout=120)
    assert p.returncode == 2, p.stderr
    assert f"{sweep}: 1000000000 runs (1000 'plant.k_e' x 1000 'plant.F_c' x 1000 'reference.frequency'), more " \
           f"than 100000 in one sweep" in one_clear_line(p.stderr)
    sweep.write_text(f'base = "{BASE}"\n[axes]\n"plant.k_e" = {{start = 1.0, stop = 2.0, num = 1000000000000}}\n')
    p = cli("batch", sweep, "--dry-run", tmpdir=tmp_path / "tmp", timeout=120)
    assert p.returncode == 2 and "'num' = 1000000000000: more than 100000 values" in one_clear_line(p.stderr)


def test_an_error_echoing_a_huge_value_is_one_short_line(tmp_path, capsys):
    """Before: the 1 MB metrics_window came back whole in the error line."""
    sc = _short(tmp_path, "s")
    sc.write_text(f'base = "{BASE}"\nstop_time = 0.2\nmetrics_window = [{", ".join(["1.0"] * 200_000)}]\n')
    assert main(["run", str(sc)]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert f"{sc}: key 'metrics_window': expected [t0, t1] in seconds, got [1.0, 1.0" in err and len(err) < 300, err


# -- outputs that are not where they should be ---------------------------------------------------------
def test_outputs_in_the_wrong_place_are_named_with_exit_2_or_3(tmp_path, capsys):
    """--output-file a folder, --out a file (or below one): exit 2 before the run; --output-file /dev/full:
    exit 3 naming it. Before: exit 4 (IsADirectoryError, NotADirectoryError), '(no path given)'."""
    sc = _short(tmp_path, "s")
    (tmp_path / "a_file").write_text("mine\n")
    (tmp_path / "a_folder").mkdir()
    for args, code, needle in [
            (["--output-file", str(tmp_path / "a_folder")], 2, f"--output-file {tmp_path / 'a_folder'}: is a folder"),
            (["--out", str(tmp_path / "a_file")], 2, f"{tmp_path / 'a_file'}: is a file, not a folder"),
            (["--out", str(tmp_path / "a_file" / "sub")], 2, f"{tmp_path / 'a_file'}: is a file, not a folder"),
            (["--output-file", str(tmp_path / "nowhere" / "x.csv")], 2, f"no folder {tmp_path / 'nowhere'}"),
            (["--out", str(tmp_path / "res"), "--output-file", "/dev/full"], 3,
             "/dev/full: No space left on device [ENOSPC]")]:
        assert main(["run", str(sc), *args]) == code, args
        err = one_clear_line(capsys.readouterr().err)
        assert needle in err, err
    assert (tmp_path / "a_file").read_text() == "mine\n" and not any((tmp_path / "a_folder").iterdir())


def test_a_record_of_other_columns_keeps_the_ones_the_metrics_need(tmp_path, capsys):
    """`record = ["plant.x"]` (docs/scenarios.md: the columns the metrics need are always recorded). Before: KeyError
    'reference.f_ref', exit 4. The metrics equal those of the run that records everything."""
    rec = _short(tmp_path, "rec", 'record = ["plant.x"]')
    full = _short(tmp_path, "full")
    for sc in (rec, full):
        assert main(["run", str(sc), "--out", str(tmp_path / "res")]) == 0
    capsys.readouterr()
    from usmforce.files import read_csv
    names = read_csv(tmp_path / "res" / "rec" / "timeseries.csv")[0]
    assert names == ["time", "reference.f_ref", "controller.u", "plant.f", "plant.f_true", "plant.x"]
    m = {n: json.loads((tmp_path / "res" / n / "metrics.json").read_text()) for n in ("rec", "full")}
    assert m["rec"]["measured"] == m["full"]["measured"] and m["rec"]["true"] == m["full"]["true"]


# -- archives: bounded extraction, no temporary folder left -------------------------------------------
@pytest.mark.parametrize("limit", ["MAX_ENTRY_BYTES", "MAX_ARCHIVE_BYTES"])
def test_an_archive_larger_than_the_limits_is_refused_before_extraction(tmp_path, capsys, monkeypatch, limit):
    """A 4.3 MB controller FMU with a 4 GB entry extracted 3.7 GB into TMPDIR per instance. The limits are lowered
    here to the size of a real FMU's binary, so that a real FMU stands for the bomb."""
    import tempfile
    from usmforce.fmi import fmu as fmu_mod
    fmu = ROOT / "fmus" / "native" / "PIDC.fmu"
    from fmpy import platform
    with zipfile.ZipFile(fmu) as zf:   # what an instance extracts: not the C sources, nor other platforms' binaries
        sizes = [i.file_size for i in zf.infolist() if not i.filename.startswith("sources/")
                 and (not i.filename.startswith("binaries/") or i.filename.startswith(f"binaries/{platform}/"))]
    monkeypatch.setattr(fmu_mod, limit, max(sizes) - 1 if limit == "MAX_ENTRY_BYTES" else sum(sizes) - 1)
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    sc = _short(tmp_path, "s", f'controller_fmu = "{fmu}"')
    assert main(["run", str(sc), "--out", str(tmp_path / "res")]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert str(fmu) in err and "refused" in err and (" bytes, more than " in err), err
    assert list(private.iterdir()) == []


def test_an_ssp_archive_that_fills_the_disk_names_its_folder_and_leaves_nothing(tmp_path):
    """Before: `usmforce_ssp_*` left behind, and the message named out/<name> instead of the temporary folder."""
    with small_tmpfs(tmp_path / "full", "256k") as where:
        sc = _short(tmp_path, "s", f'system = "{NATIVE / "usmforce.ssp"}"')
        p = subprocess.run([sys.executable, "-m", "usmforce.cli", "run", str(sc), "--out", str(tmp_path / "res")],
                           capture_output=True, text=True, cwd=ROOT, env=dict(os.environ, TMPDIR=str(where)),
                           timeout=120)
        assert p.returncode == 3, p.stderr
        err = one_clear_line(p.stderr)
        assert f"usmforce run: error: {where}/usmforce_ssp_" in err and "[ENOSPC]" in err, err
        assert list(where.iterdir()) == []


def test_the_machines_answer_a_folder_where_a_file_goes_is_exit_3_naming_the_path():
    """EISDIR / ENOTDIR reach the user as the machine's answer with the advice to give another path (docs/errors.md,
    I/O errors), not as a bug."""
    from usmforce.errors import environment_error
    for exc in (IsADirectoryError(21, "Is a directory", "/x/out.csv"), NotADirectoryError(20, "Not a directory", "/x/f/y")):
        line = environment_error(exc)
        assert line.startswith(f"{exc.filename}: {exc.strerror} [") and "give another path" in line, line


def test_an_error_line_is_cut_when_nothing_else_shortened_it(capsys):
    """A 3000-character scenario name in a message that echoes it whole: the line keeps its start and end."""
    assert main(["run", "x" * 3000]) == 2
    err = one_clear_line(capsys.readouterr().err)
    assert len(err) < 2200 and "characters left out" in err and err.startswith("usmforce run: error: xxx"), len(err)


def test_a_batch_or_suite_is_never_written_into_a_runs_folder(earlier, tmp_path, capsys):
    """A run's folder is replaced whole by its next result: a batch or suite inside it would go with it."""
    d = earlier
    before = _tree(d / "res" / "kept")
    _short(tmp_path, "base")
    sweep = tmp_path / "sw.toml"
    sweep.write_text('base = "base.toml"\n[axes]\nvariant = ["PIDC"]\n')
    suite = tmp_path / "kept.toml"
    suite.write_text(f'title = "t"\nbase = "{BASE}"\n[[runs]]\nid = "one"\nstop_time = 0.2\n'
                     f'metrics_window = [0.0, 0.2]\n')
    for args in (["batch", str(sweep), "--out", str(d / "res" / "kept")], ["suite", str(suite), "--out", str(d / "res")]):
        assert main(args) == 2
        err = one_clear_line(capsys.readouterr().err)
        assert f"{d / 'res' / 'kept'}: is the results folder of one run" in err, err
    assert _tree(d / "res" / "kept") == before


@pytest.mark.parametrize("command", ["run", "batch", "suite", "robust"])
def test_a_fifo_named_on_the_command_line_is_named_and_never_read(tmp_path, command):
    """The file a command is given: a FIFO is 'not a regular file', not 'no such file', and never opened."""
    fifo = tmp_path / "x.toml"
    os.mkfifo(fifo)
    args = ["robust", "PIDC", "--cases", fifo] if command == "robust" else [command, fifo]
    p = cli(*args, "--out", tmp_path / "res", tmpdir=tmp_path / "tmp", timeout=120)
    assert p.returncode == 2, p.stderr
    assert f"{fifo}: not a regular file (a FIFO)" in one_clear_line(p.stderr)


def test_wait_waits_for_the_holder_and_then_writes(tmp_path):
    """`usmforce run --wait`: a line naming the holder, nothing written while it holds the lock, the run once it is
    released (issue 33: 'the second is refused naming the holder, or waits if asked to')."""
    out = tmp_path / "out"
    holder = _Holder(out, "same")
    proc = subprocess.Popen([sys.executable, "-m", "usmforce.cli", "run", str(_short(tmp_path, "base")), "--out",
                             str(out), "--name", "same", "--wait"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT)
    try:
        line = proc.stderr.readline()             # printed when it starts to wait
        assert f"{out}: waiting for pid {holder.proc.pid} on {socket.gethostname()} (usmforce holder" in line, line
        assert proc.poll() is None and not (out / "same").exists()
    finally:
        holder.close()
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert (out / "same" / "metrics.json").is_file() and "results in" in stdout
