"""libcosim (Open Simulation Platform, via libcosimpy) runs the project's SSP; compared with the
project's master in Jacobi mode (libcosim's fixed-step algorithm is Jacobi) bit for bit.

At h = 1 ms the two masters pass different times to fmi2DoStep: the master t_k = k*h (double
product) and the constant h; libcosim t_k = (k * 10^6 ns) / 10^9 (correctly rounded k/1000) and
h_k = t_(k+1) - t_k (its to_double_duration), which differ from the master's in the last bit for
some k (first at k = 8: h_8 = 0.0009999999999999992). The 1 ms test shows that this is the whole
difference: each run equals, bit for bit, the Jacobi loop of the pure cores on its own time grid.
At h = 2^-9 s = 1 953 125 ns both grids are exact, and the two masters agree bit for bit.

libcosimpy runs in this process, next to FMPy (the project's master): the FMUs' Python modules
go into the same interpreter; the build's unique package prefixes make that work (tested here by
doing it, in both orders, many times).

The native flavour (ssp/native/, C FMUs, issue 15) is compared the same way (the tests at the
end): libcosim = the master's Jacobi run on the same native FMUs bit for bit at 2^-9 s, for every
variant, from the folder and from the archive; at 1 ms the same time-grid difference as above and
nothing else (each run is the cores' Jacobi loop on its own grid); and in libcosim the native and
the pythonfmu flavour give the same rows bit for bit (same grid, same arithmetic), also on the
paper suite's Jacobi runs.
"""
from __future__ import annotations

import itertools
import os
import zipfile

import numpy as np
import pytest

from usmforce.controllers import LAWS
from usmforce.plant.reference import ForceReference
from usmforce.plant.stage import USMStage
from benchmarks.libcosim import annotated_algorithm, simulate_libcosim
from usmforce.cosim.master import SimulationError, simulate
from usmforce.experiments.run import parameter_overrides
from usmforce.studies.suite import load_suite
from usmforce.ssp.read import SspFolder
from conftest import PAPER_SAMPLE_RUNS, SSP_ARCHIVE, SSP_DIR, paper_suite_sample
from usmforce.cosim.system import component_specs

H_NS = 1_000_000          # 1 ms, the paper's sampling time, in libcosim's nanoseconds
H2 = 2.0 ** -9            # 1.953125 ms = 1 953 125 ns: t_k and h exact in binary and in ns
CONTROLLERS = ("BCITSMC", "ITSMC", "SMCC", "PIDC")


def _table2(run_id: str):
    """The Table II run of that id (its first noise seed: the suite runs 5)."""
    for _, _, runs in load_suite("table2"):
        for rid, _, sc in runs:
            if rid == f"{run_id}_seed0":
                with SspFolder(sc.system) as folder:
                    return sc, parameter_overrides(sc, folder)
    raise KeyError(run_id)


def _master(overrides, stop, step, variant=None, system=SSP_DIR, **kw):
    with SspFolder(system) as folder:
        specs = component_specs(folder.ssd(variant), overrides, **kw)
    return simulate(specs, stop, step, mode="jacobi"), {s.name: s.parameters for s in specs}


def _jacobi_cores(law, params, t, h):
    """The Jacobi loop of the pure cores, FMU semantics, on times t[k] with step sizes h[k]."""
    ref, plant, ctrl = ForceReference(params["reference"]), USMStage(params["plant"]), LAWS[law](params["controller"])
    n = len(t) - 1
    rows = np.empty((n + 1, 8))
    r, u_prev = ref.value(t[0]), 0.0            # the reference publishes value(start); u starts at 0 V
    for k in range(n + 1):
        u = u_prev                              # Jacobi: the plant gets the command of the last exchange
        rows[k] = (t[k], r, u, plant.x_meas, plant.f_meas, plant.x_true, plant.v_true, plant.f_true)
        if k == n:
            break
        u_prev = ctrl.step(h[k], plant.x_meas, plant.f_meas, r)
        plant.step(t[k], h[k], u)
        r = ref.value(t[k] + h[k])              # ForceReference.step: value(current time + step size)
    return rows


@pytest.mark.parametrize("run_id", ["table2_ITSMC_1Hz", "table2_BCITSMC_1Hz"])
def test_table2_run_in_libcosim_equals_the_jacobi_master_up_to_the_time_grid(run_id):
    # BCITSMC amplifies the last-bit differences of the grids to millinewtons within seconds
    # (docs/other-tools.md); the comparison with each run's own grid stays exact all the same
    sc, ov = _table2(run_id)
    stop, n = 3.0, 3000
    lc = simulate_libcosim(SSP_DIR, variant=sc.variant, stop=stop, step=sc.step_size, overrides=ov)
    ma, params = _master(ov, stop, sc.step_size, sc.variant)
    assert lc.names == ma.names and lc.data.shape == ma.data.shape == (n + 1, 8)
    assert np.array_equal(lc.time, ma.time)
    # the two grids, as each master hands them to fmi2DoStep
    t_lc = (np.arange(n + 1) * H_NS) / 1e9
    h_lc = np.diff(t_lc)
    t_ma = np.arange(n + 1) * sc.step_size
    h_ma = np.full(n, sc.step_size)
    first = int(np.argmax((t_lc[:-1] != t_ma[:-1]) | (h_lc != h_ma)))
    assert first == 8
    # identical rows as long as the grids are identical (row k + 1 comes from the step at t_k) ...
    assert np.array_equal(lc.data[:first + 1], ma.data[:first + 1])
    # ... and each run is exactly the Jacobi loop on its own grid: nothing else differs
    assert np.array_equal(lc.data[:, 1:], _jacobi_cores(sc.variant, params, t_lc, h_lc)[:, 1:])
    assert np.array_equal(ma.data, _jacobi_cores(sc.variant, params, t_ma, h_ma))


@pytest.mark.parametrize("law", CONTROLLERS)
def test_each_variant_of_the_archive_agrees_bit_for_bit(law):
    _, ov = _table2(f"table2_{law}_1Hz")
    lc = simulate_libcosim(SSP_ARCHIVE, variant=law, stop=1.0, step=H2, overrides=ov)
    ma, _ = _master(ov, 1.0, H2, law)
    assert lc.names == ma.names
    assert np.array_equal(lc.data, ma.data)


def test_changing_the_controller_source_swaps_the_controller_in_libcosim():
    u = {}
    for law in CONTROLLERS:
        _, ov = _table2(f"table2_{law}_1Hz")
        fmu = SSP_DIR / "resources" / f"{law}.fmu"
        # SystemStructure.ssd is the BCITSMC variant; its controller's source becomes `fmu`
        lc = simulate_libcosim(SSP_DIR, controller_fmu=fmu, keep_bindings=False, stop=1.5, step=H2, overrides=ov)
        ma, _ = _master(ov, 1.5, H2, controller_fmu=fmu, keep_bindings=False)
        assert np.array_equal(lc.data, ma.data), law
        u[law] = lc.column("controller.u")
    for a, b in itertools.combinations(CONTROLLERS, 2):  # four different controllers really ran
        assert not np.array_equal(u[a], u[b]), (a, b)


def test_the_archive_runs_unchanged_with_libcosims_own_step_and_bindings():
    archive = SSP_ARCHIVE
    with SspFolder(archive) as folder:
        assert annotated_algorithm(folder.root / "SystemStructure.ssd") == (1e-3, 0)
        params = {s.name: s.parameters for s in component_specs(folder.ssd())}
    # step=None: libcosim takes the step from the annotation (the library checks the samples'
    # times against it); apply_parameters=False: only libcosim's loader applies the bindings
    lc = simulate_libcosim(archive, step=None, stop=1.0, apply_parameters=False)
    assert lc.meta["ssd"] == str(archive) and lc.meta["step"] == 1e-3
    t = (np.arange(1001) * H_NS) / 1e9
    assert np.array_equal(lc.data[:, 1:], _jacobi_cores("BCITSMC", params, t, np.diff(t))[:, 1:])


def test_libcosim_applies_only_the_first_parameter_binding_and_the_library_applies_all(tmp_path):
    ssd = (SSP_DIR / "SystemStructure.ssd").read_text()
    binding = '<ssd:ParameterBinding source="resources/plant_nominal.ssv"/>'
    assert ssd.count(binding) == 1 and ssd.count("<ssd:ParameterBinding ") == 2  # one per component
    second = '<ssd:ParameterBinding source="resources/membrane_3layer.ssv"/>'
    (tmp_path / "SystemStructure.ssd").write_text(ssd.replace(binding, binding + second))
    os.symlink(SSP_DIR / "resources", tmp_path / "resources")
    three, _ = _master(None, 0.5, H2, system=tmp_path)
    one, _ = _master(None, 0.5, H2)
    assert not np.array_equal(three.data, one.data)
    assert np.array_equal(simulate_libcosim(tmp_path, stop=0.5, step=H2).data, three.data)
    # libcosim by itself ignores the second binding (it treats it as an alternative set)
    assert np.array_equal(simulate_libcosim(tmp_path, stop=0.5, step=H2, apply_parameters=False).data, one.data)


def test_an_invalid_parameter_is_an_error_with_the_fmus_reason_and_the_process_lives_on():
    with pytest.raises(SimulationError) as err:
        simulate_libcosim(SSP_DIR, stop=0.01, overrides={"plant": {"m": -1.0}})
    assert "m = -1.0 kg is outside its admissible range" in str(err.value)
    assert len(err.value.result.data) == 0          # it failed in the initialisation
    ok = simulate_libcosim(SSP_DIR, stop=0.01)      # libcosim and the FMUs still work afterwards
    ma, _ = _master(None, 0.01, 1e-3)
    assert np.array_equal(ok.data[:9], ma.data[:9])  # identical grids up to k = 8 (see above)


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_controller_variant_tracks_the_s_curve_in_libcosim_without_saturating(law):
    """Issue 12: bit-equality with the project's Jacobi mode passed while the loop oscillated at
    +/-10 V; here libcosim's own run of each variant of the generated archive, with its own
    bindings, must track: the true force within 15 % of the 0.1 N S-curve after the start and
    no sample at the actuator limit."""
    lc = simulate_libcosim(SSP_ARCHIVE, variant=law, stop=4.0, step=None)
    t, u = lc.time, lc.column("controller.u")
    e = lc.column("plant.f_true") - lc.column("reference.f_ref")
    w = t >= 2.0
    assert np.max(np.abs(e[w])) < 0.015
    assert np.max(np.abs(u[w])) < 10.0 - 1e-9


# ---- the native flavour (ssp/native: C FMUs, no Python in them) ------------------------------------
NATIVE_DIR = SSP_DIR / "native"
NATIVE_ARCHIVE = NATIVE_DIR / "usmforce.ssp"
NATIVE_SYSTEMS = {"folder": NATIVE_DIR, "archive": NATIVE_ARCHIVE}


@pytest.fixture(scope="session")
def native_built():
    if not (NATIVE_DIR / "resources" / "USMPlant.fmu").is_file() or not NATIVE_ARCHIVE.is_file():
        pytest.fail(f"{NATIVE_DIR}: no native FMUs or archive: run `usmforce build` (make test does)")
    with SspFolder(NATIVE_ARCHIVE) as folder:   # the archive's variants are the native FMUs
        assert set(folder.variants()) == set(LAWS)
        for fmu in (folder.root / "resources").glob("*.fmu"):
            with zipfile.ZipFile(fmu) as zf:
                assert 'needsExecutionTool="false"' in zf.read("modelDescription.xml").decode(), fmu.name


@pytest.mark.parametrize("system", sorted(NATIVE_SYSTEMS))
@pytest.mark.parametrize("law", sorted(LAWS))
def test_native_variants_in_libcosim_equal_the_jacobi_master_bit_for_bit(native_built, law, system):
    """Every variant of the native SSP (folder and archive), Table II parameters, at 2^-9 s (both
    masters' time grids exact): libcosim = the master in Jacobi order on the same native FMUs."""
    _, ov = _table2(f"table2_{law}_1Hz")
    lc = simulate_libcosim(NATIVE_SYSTEMS[system], variant=law, stop=1.0, step=H2, overrides=ov)
    ma, _ = _master(ov, 1.0, H2, law, system=NATIVE_DIR)
    assert lc.names == ma.names and lc.data.shape == ma.data.shape == (513, 8)
    assert np.array_equal(lc.data, ma.data)
    assert np.ptp(ma.column("plant.f_true")) > 0.01   # the loop moved


@pytest.mark.parametrize("law", sorted(LAWS))
def test_native_in_libcosim_at_1ms_differs_from_the_master_only_by_the_time_grid_and_equals_pythonfmu(native_built, law):
    """At 1 ms libcosim hands fmi2DoStep t_k = k 10^6 ns / 10^9 and h_k = t_(k+1) - t_k (see the
    top of this file), the master t_k = k h and h. Native FMUs in libcosim: identical to the master's
    Jacobi run up to the first grid difference (k = 8), each run exactly the cores' Jacobi loop on
    its own grid; and libcosim gives the native and the pythonfmu flavour's rows bit for bit."""
    sc, ov = _table2(f"table2_{law}_1Hz")
    stop, n = 2.0, 2000
    native = simulate_libcosim(NATIVE_DIR, variant=law, stop=stop, step=1e-3, overrides=ov)
    python = simulate_libcosim(SSP_DIR, variant=law, stop=stop, step=1e-3, overrides=ov)
    assert native.names == python.names
    assert np.array_equal(native.data, python.data)
    ma, params = _master(ov, stop, 1e-3, law, system=NATIVE_DIR)
    assert native.data.shape == ma.data.shape == (n + 1, 8)
    assert np.array_equal(native.time, ma.time)
    t_lc = (np.arange(n + 1) * H_NS) / 1e9
    first = int(np.argmax((t_lc[:-1] != np.arange(n) * 1e-3) | (np.diff(t_lc) != 1e-3)))
    assert first == 8
    assert np.array_equal(native.data[:first + 1], ma.data[:first + 1])
    assert not np.array_equal(native.data, ma.data)   # the grids differ, and so do the runs
    assert np.array_equal(native.data[:, 1:], _jacobi_cores(law, params, t_lc, np.diff(t_lc))[:, 1:])
    assert np.array_equal(ma.data, _jacobi_cores(law, params, np.arange(n + 1) * 1e-3, np.full(n, 1e-3)))


def test_both_archives_unchanged_give_the_same_rows_in_libcosim(native_built):
    """libcosim alone (its own SSP loader, its bindings, the annotation's 1 ms step) on the two
    generated archives: pythonfmu and native flavour, every variant, bit for bit."""
    for law in sorted(LAWS):
        runs = [simulate_libcosim(a, variant=law, step=None, stop=1.0, apply_parameters=False)
                for a in (SSP_ARCHIVE, NATIVE_ARCHIVE)]
        assert runs[0].names == runs[1].names
        assert np.array_equal(runs[0].data, runs[1].data), law


@pytest.mark.long
def test_the_paper_suites_jacobi_runs_give_the_same_rows_in_libcosim_with_either_flavour(native_built, monkeypatch):
    """The Jacobi runs of the paper suite's sample (conftest.paper_suite_sample: every variant, a membrane of
    Table III, the approach from free space; USMF_WHOLE_SUITE=1: all 29), their first 2 s at 1 ms, in libcosim
    with the scenario's values: the native SSP and the pythonfmu SSP give the same rows bit for bit."""
    monkeypatch.chdir(SSP_DIR.parent)
    n = 0
    for _, run_id, sc in paper_suite_sample("jacobi"):
        assert sc.system == NATIVE_DIR and sc.controller_fmu is None
        with SspFolder(sc.system) as folder:
            ov = parameter_overrides(sc, folder)
        native = simulate_libcosim(NATIVE_DIR, variant=sc.variant, stop=2.0, step=sc.step_size, overrides=ov)
        python = simulate_libcosim(SSP_DIR, variant=sc.variant, stop=2.0, step=sc.step_size, overrides=ov)
        assert native.names == python.names, run_id
        assert np.array_equal(native.data, python.data), run_id
        n += 1
    assert n == PAPER_SAMPLE_RUNS // 2
