"""The two flavours of the FMUs (pythonfmu in ./ssp, native C in ./ssp/native) as scenarios, sweeps and
the robustness suite select them: the same runs give the same bytes either way, and the keys that
pick a flavour are checked.

Where this holds: bit-equality of the C and the Python code holds on one machine, where both call the same
libm in processes on the same glibc code path (linux64 here; with FMA or without, not across the two, nor
across platforms: docs/native.md "Across platforms").
"""
from __future__ import annotations

import json
import math

import pytest

from conftest import SSP_DIR
from usmforce.batch.runner import run_batch
from usmforce.experiments.scenario import ScenarioError, from_dict, with_flavour
from usmforce.studies.robust import run_robust


@pytest.fixture(autouse=True)
def in_checkout(monkeypatch):
    monkeypatch.chdir(SSP_DIR.parent)   # ./ssp and ./ssp/native are the checkout's builds
    if not (SSP_DIR / "native" / "resources" / "USMPlant.fmu").is_file():
        pytest.fail("ssp/native has no FMUs: run `usmforce build` with a C compiler (make test does)")


def test_flavour_picks_the_system_and_is_checked():
    assert from_dict({"flavour": "native"}, "t").system == SSP_DIR / "native"
    assert from_dict({"flavour": "python"}, "t").system == SSP_DIR
    with pytest.raises(ScenarioError, match="'system' and 'flavour' both given"):
        from_dict({"flavour": "native", "system": "/x"}, "t")
    with pytest.raises(ScenarioError, match="key 'flavour': 'c'"):
        from_dict({"flavour": "c"}, "t")
    assert with_flavour({"system": "/x"}, "auto", "t") == {"system": "/x"}       # auto keeps an explicit system
    assert with_flavour({}, "auto", "t") == {"flavour": "native"}                 # native is built here
    with pytest.raises(ScenarioError, match="names its own system"):
        with_flavour({"system": "/x"}, "native", "t")


def test_a_sweep_over_both_flavours_gives_the_same_bytes(tmp_path):
    (tmp_path / "short.toml").write_text(f'base = "{SSP_DIR.parent}/scenarios/paper/base.toml"\nstop_time = 1.5\n'
                                         'metrics_window = [0.5, 1.5]\nmode = "jacobi"\n[plant]\nseed = 3\n')
    (tmp_path / "sweep.toml").write_text('base = "short.toml"\n[axes]\nflavour = ["python", "native"]\n'
                                         'variant = ["ITSMC", "SMCC"]\n')
    s = run_batch(tmp_path / "sweep.toml", tmp_path / "out", workers=2, echo=lambda *_: None, plots=False)
    assert s.done == 4 and s.failed == 0
    runs = {json.loads((d / "run.json").read_text())["axes"]["flavour"] + "/" +
            json.loads((d / "run.json").read_text())["axes"]["variant"]: d for d in (tmp_path / "out" / "runs").iterdir()}
    for law in ("ITSMC", "SMCC"):
        py, nat = runs[f"python/{law}"], runs[f"native/{law}"]
        assert (py / "timeseries.csv").read_bytes() == (nat / "timeseries.csv").read_bytes(), law
        prov = json.loads((nat / "provenance.json").read_text())
        assert all("native" in str(c["fmu"]) or c["sha256"] for c in prov["components"].values())


def test_robustness_screen_is_the_same_in_both_flavours(tmp_path):
    kw = dict(controllers=["PIDC"], only=["nominal", "zero_start"], workers=2, echo=lambda *_: None, plots=False,
              stop_time=1.5)
    py = run_robust(out=tmp_path / "py", flavour="python", **kw)
    nat = run_robust(out=tmp_path / "nat", flavour="native", **kw)
    key = lambda c: (c["case"], c["mode"])  # noqa: E731
    strip = lambda c: {k: v for k, v in c.items() if k not in ("wall_s", "run")}  # noqa: E731
    for cells in (py.cells, nat.cells):   # every run ran to its end (two flavours failing alike are not equal runs)
        assert sorted(map(key, cells)) == [(case, mode) for case in ("nominal", "zero_start")
                                           for mode in ("gauss-seidel", "jacobi")], cells
        assert all(c["error"] is None and math.isfinite(c["e_rms_true"]) for c in cells), cells
    assert [strip(c) for c in sorted(py.cells, key=key)] == [strip(c) for c in sorted(nat.cells, key=key)]


def test_auto_keeps_a_law_without_a_native_fmu_on_the_pythonfmu_flavour(tmp_path, monkeypatch):
    """A controller with no C core (a Python-only law: no controller_fmu/c/<law>.[ch]) has no FMU in
    ./ssp/native: auto gives its runs the pythonfmu system, the others the native one."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ssp" / "native" / "resources").mkdir(parents=True)
    for name in ("USMPlant", "ForceReference", "PIDC"):
        (tmp_path / "ssp" / "native" / "resources" / f"{name}.fmu").write_bytes(b"")
    assert with_flavour({"variant": "PIDC"}, "auto", "t")["flavour"] == "native"
    assert with_flavour({"variant": "MYPI"}, "auto", "t")["flavour"] == "python"
    assert with_flavour({"controller_fmu": "/x/Any.fmu"}, "auto", "t")["flavour"] == "native"
    with pytest.raises(ScenarioError, match="sets flavour 'python' itself"):
        with_flavour({"flavour": "python"}, "native", "t")
