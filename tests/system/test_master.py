"""The orchestrator against an independent second implementation, and its data flow."""
from __future__ import annotations

import numpy as np
import pytest

from usmforce.fmi.fmu import FmuInstance
from usmforce.cosim.cores import COLUMNS, simulate_cores
from usmforce.cosim.master import simulate
from usmforce.experiments.run import parameter_overrides
from usmforce.experiments.scenario import from_dict
from conftest import SSP_DIR, fmu_path, laws
from usmforce.ssp.read import SspFolder
from usmforce.cosim.system import component_specs


def _specs(variant="BCITSMC", overrides=None):
    with SspFolder(SSP_DIR) as folder:
        return component_specs(folder.ssd(variant), overrides)


@pytest.mark.parametrize("variant", laws())
def test_gauss_seidel_equals_inprocess_cores_bit_for_bit(variant):
    """Every law's controller FMU in the paper loop (the SSD's plant and reference FMUs, 1.5 s) gives the rows of
    the in-process cores, a second implementation of the loop (usmforce.cosim.cores): what the cores' tests assert
    of a law in closed loop (tests/unit/test_controllers_closed_loop.py: the output limit, the impedance's static
    error, anti-windup, recovery) holds for its FMU."""
    res = simulate(_specs(variant), 1.5)
    assert res.names == COLUMNS
    _, ref = simulate_cores(variant, stop=1.5)
    assert np.array_equal(res.data, ref)  # the FMI layer adds no error at all


def test_jacobi_equals_the_loop_with_one_step_delay_on_the_command():
    res = simulate(_specs(), 1.0, mode="jacobi")
    _, ref = simulate_cores("BCITSMC", stop=1.0, mode="jacobi")
    assert np.array_equal(res.data, ref)
    # and the delay is exactly one step: the command applied at t_k is what GS would compute
    # from the same controller inputs one step earlier: u_J[k] = law(inputs at t_(k-1))
    gs = simulate(_specs(), 1.0)
    u_j, u_gs = res.column("controller.u"), gs.column("controller.u")
    assert u_j[0] == 0.0 and u_j[1] == u_gs[0]  # same state until the delayed command acts
    assert not np.array_equal(u_j[2:], u_gs[2:])


def test_time_comes_from_an_integer_counter():
    res = simulate(_specs(), 2.0, step=1e-3)
    assert np.array_equal(res.time, np.arange(2001) * 1e-3)


def test_parameter_sets_and_overrides_reach_the_fmus():
    sc = from_dict({"parameter_sets": {"plant": ["membrane_3layer"]}, "plant": {"seed": 7, "c": 5.5},
                    "controller": {"k_i": 12.0}, "reference": {"frequency": 1.0}}, "test")
    with SspFolder(SSP_DIR) as folder:
        specs = component_specs(folder.ssd("BCITSMC"), parameter_overrides(sc, folder))
    from usmforce.plant import stage
    expect = {"plant": dict(stage.membrane(3), c=5.5, x0=stage.static_position(stage.PRELOAD, 2.1e4, 1.5)),
              "controller": {"k_i": 12.0}, "reference": {"frequency": 1.0}}
    for spec in specs:
        with FmuInstance(spec.fmu, spec.name) as inst:
            inst.set(spec.parameters)
            names = list(expect[spec.name])
            assert inst.get(names) == pytest.approx([expect[spec.name][n] for n in names], rel=1e-15)
            if spec.name == "plant":
                assert inst.get(["seed"]) == [7]  # an Integer parameter


def test_fmpy_reads_the_built_ssp_against_the_schema():
    from fmpy.ssp.ssd import read_ssd
    ssd = read_ssd(str(SSP_DIR / "usmforce.ssp"), validate=True)  # fmpy validates against SSP 1.0
    names = [c.name for c in ssd.system.elements]
    assert names == ["reference", "controller", "plant"]
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("controller", "u", "plant", "u") in conns and ("plant", "f", "controller", "f") in conns


def test_a_recorded_subset_in_any_order_is_those_columns_of_the_cores_engine():
    """Recording only some outputs, out of their order (the recorder copies runs of consecutive
    outputs as slices, the others one by one): the columns equal the cores engine's."""
    wanted = ["plant.f_true", "controller.u", "plant.x", "plant.f", "plant.v_true", "reference.f_ref"]
    res = simulate(_specs(), 0.5, record=wanted)
    _, ref = simulate_cores("BCITSMC", stop=0.5)
    assert res.names == ["time"] + wanted
    assert np.array_equal(res.data, ref[:, [COLUMNS.index(n) for n in res.names]])


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
def test_progress_is_reported_every_hundredth_step_and_changes_no_row(mode):
    calls = []
    res = simulate(_specs(), 0.55, mode=mode, progress=lambda k, n: calls.append((k, n)))
    assert calls == [(k, 550) for k in range(0, 550, 5)]        # after steps 0, N/100, 2 N/100, ... < N
    _, ref = simulate_cores("BCITSMC", stop=0.55, mode=mode)
    assert np.array_equal(res.data, ref)


K_FAIL = 300   # the failing call is the one made while stepping from t_300 = 0.3 s


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("component,call", [("controller", "set_inputs"), ("controller", "do_step"),
                                            ("controller", "get_outputs"), ("plant", "set_inputs"),
                                            ("plant", "do_step"), ("plant", "get_outputs")])
def test_an_error_status_from_any_step_call_names_the_fmu_the_call_and_the_time(monkeypatch, mode, component, call):
    """Each per-step FMI call answers fmi2Error (3) once, at step K_FAIL: the error names the FMU,
    the call and the time the call belongs to, the rows before it are kept (equal to a healthy
    run's), every instance is freed and the failed one gets no fmi2Terminate."""
    import usmforce.cosim.master as master
    from usmforce.cosim.master import SimulationError
    made = []

    class Failing(master.FmuInstance):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

        def lean_calls(self, *args):
            calls = super().lean_calls(*args)
            if self.name == component:
                real, count = getattr(calls, call), [0]
                fail_at = K_FAIL + 2 if call == "get_outputs" else K_FAIL + 1   # get: once more at t_0

                def failing():
                    count[0] += 1
                    return 3 if count[0] == fail_at else real()
                setattr(calls, call, failing)
            return calls

    monkeypatch.setattr(master, "FmuInstance", Failing)
    with pytest.raises(SimulationError) as exc:
        simulate(_specs(), 0.5, mode=mode)
    outputs = "u" if component == "controller" else "x, f, x_true, v_true, f_true"
    fmi = {"set_inputs": "fmi2SetReal", "do_step": "fmi2DoStep", "get_outputs": f"fmi2GetReal({outputs})"}[call]
    # outputs read after a step belong to t_k+1, but the Gauss-Seidel controller's u_k to t_k
    t = 0.3 if call != "get_outputs" or (mode == "gauss-seidel" and component == "controller") else 0.301
    assert str(exc.value).startswith(f"FMU {component!r} ({'BCITSMC' if component == 'controller' else 'USMPlant'}"
                                     f".fmu): {fmi} (status error) failed at t = {t:g} s")
    kept = exc.value.result
    _, ref = simulate_cores("BCITSMC", stop=0.5, mode=mode)
    assert kept.names == COLUMNS and kept.meta["failed_at_row"] == K_FAIL
    assert np.array_equal(kept.data, ref[:K_FAIL])
    assert [i.name for i in made] == ["reference", "controller", "plant"]
    assert all(i._fmu is None and i._tmp is None for i in made)          # all freed, folders removed
    assert [i.error for i in made] == [False, component == "controller", component == "plant"]


def test_the_step_calls_take_exact_ctypes_arguments_and_convert_nothing():
    """The lean call path: bare function pointers (no argtypes) bound to arguments of the exact C
    types; the same values come back as through FMPy's checked calls."""
    import ctypes
    from fmpy.fmi2 import fmi2Real
    clock = fmi2Real(0.0)
    with FmuInstance(fmu_path("ForceReference"), "reference") as inst:
        with pytest.raises(TypeError, match="clock must be"):
            inst.lean_calls([], ["f_ref"], 0.0, 1e-3)
        calls = inst.lean_calls([], ["f_ref"], clock, 1e-3)
        assert calls.set_inputs is None
        for f in (calls.do_step, calls.get_outputs):
            assert f.func.argtypes == () and not f.keywords
            assert all(type(a) in (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, fmi2Real)
                       or isinstance(a, ctypes.Array) for a in f.args)
        inst.initialize(0.0)
        seen = []
        for k in range(5):
            clock.value = k * 1e-3
            assert calls.do_step() == 0 and calls.get_outputs() == 0
            seen.append(calls.out[0])
            assert inst.get(["f_ref"]) == [calls.out_view[0]]
        assert seen == list(simulate_cores("BCITSMC", stop=0.005)[1][1:, 1])
