"""The command line as a user meets it: fmpy-like `run` options, help, version, exit codes,
progress only on a terminal, dry runs, workers that die with a SIGKILLed client."""
from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from usmforce.cli import build_parser, main
from usmforce.files import read_csv
from usmforce.reports.tables import mn
from usmforce.experiments.run import simulate_scenario
from usmforce.experiments.scenario import load, resolve
from conftest import ROOT

CLI = [sys.executable, "-m", "usmforce.cli"]


def test_run_with_set_and_stop_time_redirected_leaves_a_clean_log(tmp_path):
    log = tmp_path / "log"
    with open(log, "w") as fh:
        p = subprocess.run(CLI + ["run", "scenarios/paper/base.toml", "--set", "controller.k_1=0.2", "--stop-time", "4",
                                  "--out", str(tmp_path / "res"), "--output-file", str(tmp_path / "f.csv")],
                           stdout=fh, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    text = log.read_text()
    assert "\r" not in text and "%" not in text and len(text.splitlines()) == 1
    assert "\r" not in p.stderr and p.stderr == ""          # not a terminal: nothing drawn
    # independent: the scenario edited by hand, the window set by hand
    sc = load(resolve("paper/base"))
    sc.stop_time, sc.metrics_window = 4.0, (2.0, 4.0)
    sc.overrides["controller"] = {"k_1": 0.2}
    ref = simulate_scenario(sc)
    names, data = read_csv(tmp_path / "res" / "base" / "timeseries.csv")
    assert names == ref.names and np.array_equal(data, ref.data)
    assert (tmp_path / "f.csv").read_bytes() == (tmp_path / "res" / "base" / "timeseries.csv").read_bytes()
    e = ref.column("plant.f") - ref.column("reference.f_ref")
    w = (ref.time >= 2.0) & (ref.time <= 4.0)
    assert f"base: stable, e_rms {mn(float(np.sqrt(np.mean(e[w] ** 2))))} mN" in text and "over 2..4 s" in text
    prov = json.loads((tmp_path / "res" / "base" / "provenance.json").read_text())
    assert prov["components"]["controller"]["parameters"]["k_1"] == 0.2
    assert prov["scenario"]["metrics_window"] == [2.0, 4.0]


def test_progress_is_drawn_on_a_terminal_only(tmp_path):
    master, slave = pty.openpty()
    try:
        p = subprocess.Popen(CLI + ["run", "paper/base", "--stop-time", "1", "--out", str(tmp_path)], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=slave, text=True)
        os.close(slave)
        chunks = []
        while True:
            try:
                b = os.read(master, 4096)
            except OSError:
                break
            if not b:
                break
            chunks.append(b)
        out = p.communicate(timeout=120)[0]
    finally:
        os.close(master)
    err = b"".join(chunks).decode()
    assert p.returncode == 0
    assert "\r" in err and " 99 %" in err                  # drawn on the terminal ...
    assert "\r" not in out and len(out.splitlines()) == 1   # ... never on stdout


def test_quiet_and_verbose(tmp_path):
    q = subprocess.run(CLI + ["-q", "run", "paper/base", "--stop-time", "0.2", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert q.returncode == 0 and q.stderr == "" and len(q.stdout.splitlines()) == 1
    v = subprocess.run(CLI + ["run", "paper/base", "--stop-time", "0.2", "--set", "controller.rho=1.5", "-v",
                              "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert v.returncode == 2
    # -v passes the FMU's own log message through, before the one error line
    assert "DEBUG usmforce.fmi.fmu: controller (BCITSMC.fmu) [error]: controller: invalid parameter: rho" in v.stderr
    assert v.stderr.splitlines()[-1].startswith("usmforce run: error: ")


def test_version_is_the_package_version(capsys):
    """`usmforce --version` (in this process: the parser is the command's) prints pyproject.toml's version."""
    import tomllib
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"usmforce {version}\n"


def test_every_subcommand_has_a_description_and_an_example(capsys):
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"run", "suite", "batch", "tune", "robust", "check-controller"} <= set(sub.choices)
    for name in sub.choices:
        with pytest.raises(SystemExit) as info:
            main([name, "--help"])
        assert info.value.code == 0
        text = capsys.readouterr().out
        usage, _, rest = text.partition("\n\n")
        assert rest.strip() and not rest.startswith("positional") and not rest.startswith("options"), name
        example = text.split("example:\n", 1)[1].split("\n")[0].strip()
        assert example.startswith(f"usmforce {name}"), name


@pytest.mark.parametrize("args,code,needle", [
    (["run", "paper/base", "--set", "controller.k_1"], 2, "--set 'controller.k_1': expected KEY=VALUE"),
    (["run", "paper/base", "--set", "plant.mass=1"], 2, "override plant.mass: USMPlant.fmu has no parameter 'mass'"),
    (["run", "paper/base", "--set", "reference.shape=sine"], 2, "key 'reference.shape': unknown shape 'sine'"),
    (["run", "paper/base", "--stop-time", "0.3", "--set", "plant.f_range=0.08"], 3, "beyond the sensor range"),
])
def test_exit_codes_usage_and_failed_run(tmp_path, capsys, args, code, needle):
    assert main(args + ["--out", str(tmp_path)]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("usmforce run: error: ") and needle in err[-1]


def test_exit_code_of_an_internal_error(capsys, monkeypatch):
    import usmforce.fmi.tools
    monkeypatch.setattr(usmforce.fmi.tools, "info", lambda path: 1 / 0)
    assert main(["info", "whatever.fmu"]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "ZeroDivisionError: division by zero" in err


def test_argparse_usage_error_is_2():
    p = subprocess.run(CLI + ["run"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "usage:" in p.stderr


def test_batch_dry_run_lists_the_runs_and_runs_nothing(tmp_path, capsys):
    from usmforce.batch.sweep import load_sweep
    sweep = ROOT / "scenarios" / "sweeps" / "layers.toml"
    out = tmp_path / "out"
    assert main(["batch", str(sweep), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    runs = load_sweep(sweep).runs
    listed = [line.split("\t") for line in text.splitlines() if "\t" in line][1:]
    assert [r[0] for r in listed] == [r.id for r in runs]
    assert all(r[1] == "missing" for r in listed)
    assert f"{len(runs)} runs" in text.splitlines()[0]
    assert not out.exists()


def _descendants(pid: int) -> list:
    import psutil
    return [c.pid for c in psutil.Process(pid).children(recursive=True)]


def _alive(pid: int) -> bool:
    import psutil
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_sigkill_of_a_batch_client_takes_its_workers_with_it(tmp_path):
    sweep = tmp_path / "sweep.toml"
    (tmp_path / "long.toml").write_text(f'base = "{ROOT}/scenarios/paper/base.toml"\nstop_time = 60.0\nmetrics_window = [2.0, 60.0]\n')
    sweep.write_text('base = "long.toml"\n[axes]\n"plant.seed" = [1, 2, 3, 4, 5, 6]\n')
    proc = subprocess.Popen(CLI + ["batch", str(sweep), "--out", str(tmp_path / "out"), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        workers = []
        while time.time() < deadline:
            workers = _descendants(proc.pid)
            if len(workers) >= 2 and list((tmp_path / "out").glob("runs")):
                break
            time.sleep(0.1)
        assert len(workers) >= 2, "the batch should have started its workers"
        time.sleep(1.0)                           # workers busy with their first runs
        workers = _descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)          # the client only, not its process group
        proc.wait(10)
        # a run takes far longer than this: a worker that only notices at the end of its run fails the test
        deadline = time.time() + 3
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)], "worker processes outlived their client"
    finally:
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


def test_run_writes_a_mat_file_with_the_same_numbers_as_the_csv(tmp_path):
    from scipy.io import loadmat
    out = tmp_path / "series.mat"
    assert main(["-q", "run", "paper/base", "--stop-time", "0.3", "--out", str(tmp_path / "res"),
                 "--output-file", str(out)]) == 0
    names, data = read_csv(tmp_path / "res" / "base" / "timeseries.csv")
    mat = loadmat(out)
    assert [str(n).strip() for n in mat["names"]] == names
    for i, n in enumerate(names):
        assert np.array_equal(mat[n.replace(".", "_")][:, 0], data[:, i])


def test_sweep_axis_units_come_from_the_variable_tables():
    from usmforce.reports.sweep_plots import axis_unit
    assert axis_unit("reference.frequency") == "Hz" and axis_unit("plant.k_e") == "N/m^n"
    assert axis_unit("controller.k_1") == "s" and axis_unit("stop_time") == "s"
    assert axis_unit("plant.seed") == "" and axis_unit("setup") == ""
