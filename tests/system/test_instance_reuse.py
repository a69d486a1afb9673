"""A batch's worker keeps its FMUs extracted and its instances of the project's native FMUs between runs
(usmforce.fmi.fmu.KEEP_EXTRACTED, instance, release: fmi2Reset / fmi3Reset): a run on a kept instance must give a
fresh instance's rows bit for bit, whatever the run before it set; an instance whose run failed is not kept."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import MODES, ROOT, laws
from usmforce.experiments.run import simulate_scenario
from usmforce.experiments.scenario import from_dict, load_raw, resolve, with_flavour
from usmforce.fmi import fmu


def scenario(law: str, mode: str, **more):
    raw = load_raw(resolve("paper/base"))
    raw.update(variant=law, mode=mode, stop_time=2.0, metrics_window=[1.0, 2.0], **more)
    return from_dict(with_flavour(raw, "native", "test"), "test")


@pytest.fixture
def worker(tmp_path, monkeypatch):
    """This process as a batch's worker: FMUs kept extracted in tmp_path, instances kept between runs."""
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(fmu, "KEEP_EXTRACTED", tmp_path)
    monkeypatch.setattr(fmu, "_EXTRACTED", {})
    monkeypatch.setattr(fmu, "_POOL", {})
    made = []
    real = fmu.FmuInstance.__init__

    def counted(self, *a, **k):
        made.append(a[1] if len(a) > 1 else k.get("name"))
        real(self, *a, **k)
    monkeypatch.setattr(fmu.FmuInstance, "__init__", counted)
    yield made
    for inst in list(fmu._POOL.values()):
        inst.free()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("law", laws())
def test_a_run_on_kept_instances_gives_a_fresh_runs_rows(law, mode, worker, monkeypatch):
    # the run before sets other gains, another seed, another reference and a command delay
    other = {"controller": {"u_max": 8.0}, "plant": {"seed": 7}, "reference": {"frequency": 1.0}, "command_delay": 2}
    simulate_scenario(scenario(law, mode, **other))
    assert len(worker) == 3 and len(fmu._POOL) == 3          # three instances made, kept after their run
    kept = simulate_scenario(scenario(law, mode))
    assert len(worker) == 3                                   # ... and run again: none made for the second run
    with monkeypatch.context() as m:                          # a fresh process's run
        m.setattr(fmu, "KEEP_EXTRACTED", None)
        fresh = simulate_scenario(scenario(law, mode))
    assert kept.names == fresh.names and np.array_equal(kept.data, fresh.data)


def test_the_instances_of_a_failed_run_are_not_kept(worker):
    from usmforce.cosim.master import SimulationError
    with pytest.raises(SimulationError, match="beyond the sensor range"):
        simulate_scenario(scenario("PIDC", "gauss-seidel", plant={"f_range": 0.08}))
    assert fmu._POOL == {}
    simulate_scenario(scenario("PIDC", "gauss-seidel"))
    assert len(worker) == 6 and len(fmu._POOL) == 3


def test_a_pythonfmu_or_foreign_fmus_instance_is_never_kept(worker):
    raw = load_raw(resolve("paper/base"))
    raw.update(stop_time=0.5, metrics_window=[0.1, 0.5])
    simulate_scenario(from_dict(with_flavour(raw, "python", "test"), "test"))
    assert fmu._POOL == {}


def test_an_instance_extracts_what_it_runs_only(tmp_path, monkeypatch):
    """An FMU's C sources and other platforms' binaries stay in the archive (the extraction of a native FMU with
    linux64 and win64 binaries holds this platform's folder only); the archive's platforms are still known."""
    import zipfile
    from fmpy import platform
    from conftest import native_fmu_path
    path = native_fmu_path("PIDC")
    with zipfile.ZipFile(path) as zf:
        folders = {n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/") and n.count("/") >= 2}
    if len(folders) < 2:
        pytest.skip("the FMU has binaries for this platform only (built without the win64 cross compiler)")
    monkeypatch.setattr(fmu, "KEEP_EXTRACTED", tmp_path)
    monkeypatch.setattr(fmu, "_EXTRACTED", {})
    inst = fmu.FmuInstance(path, "controller")
    try:
        folder = next(tmp_path.iterdir())
        assert sorted(p.name for p in (folder / "binaries").iterdir()) == [platform]
        assert not (folder / "sources").exists() and fmu.archive_platforms(path) == sorted(folders)
    finally:
        inst.free()
