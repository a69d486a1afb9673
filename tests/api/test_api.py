"""The Python API (usmforce.simulate) against the long way round, the example script, the API page."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

import usmforce
from usmforce.experiments.run import simulate_scenario
from usmforce.experiments.scenario import load, resolve
from conftest import ROOT



def _by_hand(stop, window, **controller):
    """The way before the API: load, edit the dataclass fields (window by hand), simulate."""
    sc = load(resolve("paper/base"))
    sc.stop_time, sc.metrics_window = stop, window
    sc.overrides.setdefault("controller", {}).update(controller)
    return simulate_scenario(sc)


def test_simulate_equals_the_edited_scenario_and_the_window_follows_the_stop_time():
    r = usmforce.simulate("paper/base", changes={"controller.k_1": 0.2}, stop_time=2)
    ref = _by_hand(2.0, (1.0, 2.0), k_1=0.2)            # window: default rule min(2, stop/2) .. stop
    assert r.names == ref.names
    assert np.array_equal(r.data, ref.data)
    assert r.scenario.metrics_window == (1.0, 2.0)
    t, e = r.time, r.column("plant.f") - r.column("reference.f_ref")
    w = (t >= 1.0) & (t <= 2.0)
    assert r.metrics["measured"]["e_rms"] == pytest.approx(np.sqrt(np.mean(e[w] ** 2)), rel=1e-12)
    assert r.metrics["measured"]["e_max"] == pytest.approx(np.max(np.abs(e[w])), rel=1e-12)
    assert r.units["plant.f"] == "N" and r.units["controller.u"] == "V" and r.units["time"] == "s"
    # the gain reached the FMU: the run differs from the default gains
    assert not np.array_equal(r.data, _by_hand(2.0, (1.0, 2.0)).data)


def test_shape_names_work_from_python_as_from_toml(tmp_path):
    toml = tmp_path / "step.toml"
    toml.write_text(f'base = "{ROOT / "scenarios/paper/base.toml"}"\nstop_time = 1.0\nmetrics_window = [0.5, 1.0]\n'
                    '[reference]\nshape = "step"\n')
    from_toml = simulate_scenario(load(toml))
    r = usmforce.simulate("paper/base", changes={"reference.shape": "step"}, stop_time=1, metrics_window=(0.5, 1.0))
    assert np.array_equal(r.data, from_toml.data)
    # and a Scenario edited in Python with a shape name (failed before: "setting shape = 'step' failed")
    sc = load(resolve("paper/base"))
    sc.overrides["reference"]["shape"] = "step"
    r2 = usmforce.simulate(sc, stop_time=1, metrics_window=(0.5, 1.0))
    assert np.array_equal(r2.data, from_toml.data)
    assert sc.overrides["reference"]["shape"] == "step"     # the caller's Scenario is not modified


@pytest.mark.parametrize("changes,needle", [
    ({"reference.shape": "sine"}, "key 'reference.shape': unknown shape 'sine'"),
    ({"controller.k_1": "big"}, "key 'controller.k_1': expected a number, got str 'big'"),
    ({"stop_tme": 3}, "set: key 'stop_tme': not a scenario key"),
    ({"mode": "parallel"}, "key 'mode': 'parallel'"),
])
def test_bad_changes_name_the_key(changes, needle):
    with pytest.raises(usmforce.ScenarioError, match=re.escape(needle)):
        usmforce.simulate("paper/base", changes=changes, stop_time=1)


def test_outputs_and_out_folder(tmp_path):
    r = usmforce.simulate("paper/base", stop_time=0.5, outputs=["plant.x"], out=tmp_path, name="short", figure=True)
    assert r.names == ["time", "reference.f_ref", "controller.u", "plant.f", "plant.f_true", "plant.x"]
    assert r.folder == tmp_path / "short"
    for f in ("timeseries.csv", "metrics.json", "provenance.json", "columns.json", "force.png"):
        assert (r.folder / f).is_file(), f
    from usmforce.files import read_csv
    names, data = read_csv(r.folder / "timeseries.csv")
    assert names == r.names and np.array_equal(data, r.data)


def test_to_pandas_without_pandas_says_how_to_install(monkeypatch):
    r = usmforce.simulate("paper/base", stop_time=0.1)
    monkeypatch.setitem(sys.modules, "pandas", None)      # as if pandas were not installed
    with pytest.raises(ImportError, match="pip install pandas"):
        r.to_pandas()


def test_to_pandas_with_pandas():
    pd = pytest.importorskip("pandas")
    r = usmforce.simulate("paper/base", stop_time=0.1)
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == r.names[1:]
    assert np.array_equal(df.index.to_numpy(), r.time) and np.array_equal(df["plant.f"].to_numpy(), r["plant.f"])


def test_example_script_runs_and_prints_what_the_api_computes(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "change_a_gain.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    changed = _by_hand(4.0, (2.0, 4.0), k_1=0.2)         # independent: the edited dataclass, window by hand
    t, e = changed.time, changed.column("plant.f") - changed.column("reference.f_ref")
    w = (t >= 2.0) & (t <= 4.0)
    rms, emax = np.sqrt(np.mean(e[w] ** 2)) * 1e3, np.max(np.abs(e[w])) * 1e3
    assert f"k_1 = 0.2  e_rms {rms:.3g} mN, e_max {emax:.3g} mN over 2..4 s" in p.stdout
    png = tmp_path / "k1_0.2.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    try:
        import pandas  # noqa: F401
        assert "units:" in p.stdout
    except ImportError:
        assert "no DataFrame: SimulationResult.to_pandas() needs pandas" in p.stdout


def test_api_reference_page_is_built_by_pdoc_and_names_the_public_api(tmp_path):
    p = subprocess.run([sys.executable, "-m", "pdoc", "usmforce", "usmforce.api", "-o", str(tmp_path)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "Warn" not in p.stderr, p.stderr
    page = (tmp_path / "usmforce.html").read_text()
    for name in usmforce.__all__:
        if name != "__version__":
            assert f'id="{name}"' in page, name           # every public name has its entry
    for method in ("to_pandas", "plot", "column", "provenance"):
        assert f'id="SimulationResult.{method}"' in page
    assert "metrics window follows" in (tmp_path / "usmforce" / "api.html").read_text()


@pytest.mark.parametrize("where", ["memory", "out"])
def test_a_bug_inside_a_run_is_not_reported_as_a_refused_run(monkeypatch, tmp_path, where):
    """A plain ValueError from inside the simulation (a bug, injected here into the master) reaches the caller as
    it is, with its traceback, and the command line calls it an internal error (exit 4); before, every
    ValueError became RunError (exit 3) and the traceback was dropped. A setting the master refuses is a
    UsmforceError (SettingError), still a refused run."""
    import usmforce.experiments.run as run_mod
    from usmforce.cli import main
    from usmforce.errors import SettingError

    def broken(*args, **kwargs):
        raise ValueError("injected bug")
    monkeypatch.setattr(run_mod, "simulate", broken)
    out = {"out": tmp_path} if where == "out" else {}
    with pytest.raises(ValueError, match="injected bug") as info:
        usmforce.simulate("paper/base", stop_time=0.01, **out)
    assert not isinstance(info.value, usmforce.UsmforceError)
    assert info.traceback[-1].name == "broken"
    assert main(["run", "paper/base", "--stop-time", "0.01", "--out", str(tmp_path / "cli")]) == 4

    def refuses(*args, **kwargs):
        raise SettingError("mode = 'x': use 'gauss-seidel' or 'jacobi'")
    monkeypatch.setattr(run_mod, "simulate", refuses)
    with pytest.raises(usmforce.UsmforceError, match="mode = 'x'"):
        usmforce.simulate("paper/base", stop_time=0.01, **out)


def test_print_of_a_result_is_one_line_naming_the_run():
    """print(result) was the whole dataclass (12 kB of scenario and arrays); now one line with the run's controller,
    order, FMUs, size, verdict and error, which are the result's own values."""
    r = usmforce.simulate("paper/base", stop_time=0.05, flavour="native")
    line = repr(r)
    assert "\n" not in line and len(line) < 200, line
    assert line.startswith("<SimulationResult base: BCITSMC, gauss-seidel, native FMUs: 51 rows x 8 columns over 0..0.05 s")
    assert f"{r.verdict}, e_rms {r.metrics['measured']['e_rms'] * 1e3:.3g} mN>" in line


def test_the_earlier_keyword_set_still_works_with_a_deprecation_warning():
    """`changes=` replaced `set=` (which shadowed Python's set): the old keyword gives the same scenario, warns once,
    and is refused beside the new one."""
    with pytest.warns(DeprecationWarning, match="set= is now changes="):
        old = usmforce.prepare("paper/base", set={"controller.k_1": 0.2, "variant": "ITSMC"})
    assert old == usmforce.prepare("paper/base", changes={"controller.k_1": 0.2, "variant": "ITSMC"})
    with pytest.raises(TypeError, match="not both"), pytest.warns(DeprecationWarning):
        usmforce.prepare("paper/base", changes={}, set={})
    with pytest.raises(TypeError, match="unexpected keyword argument 'stoptime'"):
        usmforce.prepare("paper/base", stoptime=2)


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_a_progress_callback_that_returns_false_stops_the_run_with_the_rows_so_far(loop, monkeypatch):
    """An observer can end a run (as FMPy's step_finished): the rows up to the step it stopped at, bit for bit the
    first rows of the whole run, and metrics over the part of the window that ran."""
    monkeypatch.setenv("USMFORCE_LOOP", loop)
    whole = usmforce.simulate("paper/base", stop_time=4, flavour="native")
    seen = []

    def halfway(k, n):
        seen.append(k)
        return k < n // 2
    part = usmforce.simulate("paper/base", stop_time=4, flavour="native", progress=halfway)
    k = seen[-1]
    assert k >= 2000 and len(part.data) == k + 1 and np.array_equal(part.data, whole.data[:k + 1])
    assert part.meta["stopped_at"] == pytest.approx(k * 1e-3) == part.metrics["stopped_at"]
    t = part.time
    w = (t >= 2.0 - 1e-12) & (t <= part.meta["stopped_at"] + 1e-12)          # the window 2..4 s, cut at t_k
    e = part.column("plant.f")[w] - part.column("reference.f_ref")[w]
    assert part.metrics["measured"]["e_rms"] == pytest.approx(float(np.sqrt(np.mean(e ** 2))), rel=1e-12)
