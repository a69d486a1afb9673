"""The orchestrator against an independent second implementation, and its data flow."""
from __future__ import annotations

import numpy as np
import pytest

from usmforce.fmi.fmu import FmuInstance
from usmforce.cosim.cores import COLUMNS, simulate_cores
from usmforce.cosim.master import simulate
from usmforce.experiments.run import parameter_overrides
from usmforce.experiments.scenario import from_dict
from conftest import SSP_DIR
from usmforce.ssp.read import SspFolder
from usmforce.cosim.system import component_specs


def _specs(variant="BCITSMC", overrides=None):
    with SspFolder(SSP_DIR) as folder:
        return component_specs(folder.ssd(variant), overrides)


@pytest.mark.parametrize("variant", ["BCITSMC", "PIDC"])
def test_gauss_seidel_equals_inprocess_cores_bit_for_bit(variant):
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


@pytest.mark.parametrize("variant", sorted(__import__("usmforce.controllers", fromlist=["LAWS"]).LAWS))
def test_every_controller_fmu_tracks_the_paper_s_curve_stably_within_its_limit(variant):
    """Issue 3: each controller FMU with the plant and reference FMUs at 1 ms, 0.5 Hz S-curve of
    0.1 N, one layer: bounded tracking error after the start transient, |u| <= u_max, no
    sustained saturation."""
    res = simulate(_specs(variant), 4.0)
    t, u = res.time, res.column("controller.u")
    e = res.column("plant.f_true") - res.column("reference.f_ref")
    w = t >= 2.0
    assert np.all(np.isfinite(res.data))
    assert np.max(np.abs(e[w])) < 0.2 * 0.1          # within 20 % of the S-curve amplitude
    assert np.max(np.abs(u)) <= 10.0                  # u_max of every law's table
    assert np.mean(np.abs(u[w]) >= 10.0 - 1e-9) < 0.01  # not riding the limit (no limit cycle)


def test_fmpy_reads_the_built_ssp_against_the_schema():
    from fmpy.ssp.ssd import read_ssd
    ssd = read_ssd(str(SSP_DIR / "usmforce.ssp"), validate=True)  # fmpy validates against SSP 1.0
    names = [c.name for c in ssd.system.elements]
    assert names == ["reference", "controller", "plant"]
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("controller", "u", "plant", "u") in conns and ("plant", "f", "controller", "f") in conns
