"""The CLI end to end: a Table II scenario, bad scenario files, failures that keep earlier results."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from usmforce.files import read_csv
from conftest import ROOT

BASE = ROOT / "scenarios" / "paper" / "base.toml"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "usmforce.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT)


def scenario(tmp_path, name, text):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def test_table2_scenario_end_to_end_metrics_match_the_csv(tmp_path):
    sc = scenario(tmp_path, "t2_itsmc", f'base = "{BASE}"\nvariant = "ITSMC"\nstop_time = 3.0\n'
                  'metrics_window = [1.0, 3.0]\n[reference]\nfrequency = 1.0\n')
    out = tmp_path / "res"
    p = cli("run", sc, "--out", out, "--figure")
    assert p.returncode == 0, p.stderr
    names, data = read_csv(out / "t2_itsmc" / "timeseries.csv")
    m = json.loads((out / "t2_itsmc" / "metrics.json").read_text())
    t = data[:, 0]
    w = (t >= 1.0 - 1e-12) & (t <= 3.0 + 1e-12)
    e = data[w, names.index("plant.f")] - data[w, names.index("reference.f_ref")]
    assert m["measured"]["e_rms"] == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert m["measured"]["e_max"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
    assert len(t) == 3001 and t[-1] == pytest.approx(3.0)
    assert (out / "t2_itsmc" / "force.png").stat().st_size > 10_000
    # FMPy reads the CSV too
    from fmpy.util import read_csv as fmpy_read_csv
    r = fmpy_read_csv(str(out / "t2_itsmc" / "timeseries.csv"))
    assert np.array_equal(r["plant.f"], data[:, names.index("plant.f")])


BAD = [
    ("malformed", "stop_time = = 3\n", "malformed TOML"),
    ("unknown_key", "stop_tme = 3.0\n", "unknown key 'stop_tme'"),
    ("wrong_type", 'stop_time = "ten"\n', "key 'stop_time': expected a number, got str"),
    ("negative_stop", "stop_time = -1.0\n", "key 'stop_time': must be > 0"),
    ("step_not_dividing", "stop_time = 1.0\nstep_size = 0.0007\n", "does not divide stop_time"),
    ("window", "stop_time = 1.0\nmetrics_window = [0.5, 2.0]\n", "key 'metrics_window'"),
    ("nan", "stop_time = nan\n", "key 'stop_time': nan is not finite"),
    ("variant", 'variant = "LQR"\n', "unknown controller variant 'LQR'"),
    ("override", "[plant]\nmass = 1.0\n", "override plant.mass: USMPlant.fmu has no parameter 'mass'"),
    ("bad_value", "[plant]\nm = -0.05\n", "m = -0.05 kg is outside its admissible range"),
    ("bad_n", "[plant]\nn = 0.5\n", "n = 0.5 is outside its admissible range"),
    ("set", '[parameter_sets]\nplant = ["membrane_9layer"]\n', "parameter set 'membrane_9layer'"),
    ("shape", '[reference]\nshape = "sine"\n', "unknown shape 'sine'"),
]


@pytest.mark.parametrize("name,text,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_gives_one_clear_error(tmp_path, name, text, needle):
    sc = scenario(tmp_path, name, text if name == "malformed" else f'base = "{BASE}"\n' + text)
    p = cli("run", sc, "--out", tmp_path / "res")
    assert p.returncode == 2
    assert needle in p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1
    if name not in ("variant", "override", "bad_value", "bad_n", "set"):
        assert str(sc) in p.stderr  # names the file


def test_failed_run_keeps_earlier_results(tmp_path):
    out = tmp_path / "res"
    good = scenario(tmp_path, "same", f'base = "{BASE}"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n')
    assert cli("run", good, "--out", out).returncode == 0
    before = (out / "same" / "metrics.json").read_bytes()
    other = scenario(tmp_path, "other", f'base = "{BASE}"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n')
    assert cli("run", other, "--out", out).returncode == 0
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    bad = scenario(bad_dir, "same", f'base = "{BASE}"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n'
                   '[plant]\nF_s = 0.01\n')
    p = cli("run", bad, "--out", out)
    assert p.returncode == 2 and "F_s = 0.01 N must be >= F_c" in p.stderr
    assert (out / "same" / "metrics.json").read_bytes() == before      # the earlier result survives
    assert (out / "other" / "metrics.json").is_file()
    assert "F_s = 0.01 N" in json.loads((out / "same.failed" / "error.json").read_text())["error"]


@pytest.mark.parametrize("repeat", ["0", "-2"])
def test_bench_refuses_a_repeat_below_one_before_measuring(tmp_path, repeat):
    out = tmp_path / "bench.json"
    p = cli("bench", "--repeat", repeat, "--out", out)
    assert p.returncode == 2 and f"--repeat {repeat}" in p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1 and not out.exists()


def test_bench_against_refuses_a_ref_that_does_not_exist_before_building(tmp_path):
    out = tmp_path / "bench_against.json"
    p = cli("bench", "--against", "no-such-branch-or-tag", "--out", out)
    assert p.returncode == 2 and "'no-such-branch-or-tag': no such commit, tag or branch" in p.stderr
    assert "Traceback" not in p.stderr and not out.exists() and "worktree" not in p.stdout
