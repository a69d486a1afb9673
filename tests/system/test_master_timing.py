"""The master's timing options (command delay, connections at 0 at the first exchange, a
dropout sample) against a hand-written loop of the pure cores, and against each other.

The hand-written loop below is written from the definitions in usmforce.cosim.master's docstring,
not from usmforce.cosim.cores, so it is a third implementation: the FMU master, the cores engine
and this loop must agree bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from usmforce.controllers import LAWS
from usmforce.plant.reference import ForceReference
from usmforce.plant.stage import USMStage
from usmforce.cosim.cores import simulate_cores
from usmforce.cosim.master import simulate
from usmforce.experiments.run import simulate_scenario
from usmforce.experiments.scenario import ScenarioError, from_dict
from usmforce.ssp.read import SspFolder
from conftest import SSP_DIR
from usmforce.cosim.system import component_specs

STOP = 0.6


def _specs(variant="BCITSMC"):
    with SspFolder(SSP_DIR) as folder:
        return component_specs(folder.ssd(variant))


def _run(variant="BCITSMC", mode="gauss-seidel", delay=0, zero_start=False, dropout=(), loop=None):
    return simulate(_specs(variant), STOP, mode=mode, delays={"plant.u": delay} if delay else None,
                    zero_start=zero_start, zero_inputs={k: ["controller.x", "controller.f"] for k in dropout},
                    loop=loop)


def _hand_loop(variant, mode, delay, zero_start, dropout, stop=STOP, h=1e-3):
    """Rows (time, f_ref, u, x, f, x_true, v_true, f_true) from the definitions:
    Gauss-Seidel: the controller reads the outputs at t_k, its u_k is exchanged at t_k;
    Jacobi: the plant gets the controller output of the previous exchange;
    a delay of d steps hands the plant the exchanged value of d exchanges ago (0 V before);
    zero_start zeroes what the controller reads at t_0; a dropout zeroes its x and f."""
    with SspFolder(SSP_DIR) as folder:
        params = {c: dict(v.parameters) for c, v in folder.ssd(variant).components.items()}
    ref, plant, law = ForceReference(params["reference"]), USMStage(params["plant"]), LAWS[variant](params["controller"])
    n = round(stop / h)
    rows = []
    exchanged = []                       # value of controller.u at each exchange, oldest first
    u_out = 0.0                          # controller output after initialisation
    r = ref.value(0.0)
    for k in range(n + 1):
        t = k * h
        seen = [plant.x_meas, plant.f_meas, r]
        if zero_start and k == 0:
            seen = [0.0, 0.0, 0.0]
        if k in dropout:
            seen[0] = seen[1] = 0.0
        if mode == "jacobi":
            at_exchange = u_out
            u_out = law.step(h, *seen)   # stepped from the exchange, its output read after the step
        else:
            u_out = law.step(h, *seen)
            at_exchange = u_out
        exchanged.append(at_exchange)
        applied = exchanged[k - delay] if k >= delay else 0.0
        rows.append((t, r, at_exchange, plant.x_meas, plant.f_meas, plant.x_true, plant.v_true, plant.f_true))
        if k == n:
            break
        plant.step(t, h, applied)
        r = ref.value(t + h)
    return np.array(rows)


@pytest.mark.parametrize("loop", ["python", "compiled"])   # the master's two loops (usmforce.cosim.native_loop)
@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("variant,delay,zero_start,dropout", [
    ("BCITSMC", 2, False, ()), ("SMCC", 0, True, ()), ("PIDC", 1, True, (300,)), ("FPI", 0, False, (0, 250))])
def test_master_options_equal_the_hand_written_loop_and_the_cores_engine(variant, mode, delay, zero_start, dropout,
                                                                         loop):
    res = _run(variant, mode, delay, zero_start, dropout, loop)
    expect = _hand_loop(variant, mode, delay, zero_start, set(dropout))
    assert np.array_equal(res.data, expect)
    _, cores = simulate_cores(variant, stop=STOP, mode=mode, command_delay=delay, zero_start=zero_start,
                              dropout_steps=dropout,
                              **{k: v for k, v in zip(("plant", "law", "reference"), _params(variant))})
    assert np.array_equal(res.data, cores)


@pytest.mark.parametrize("mode", ["gauss-seidel", "jacobi"])
def test_dropouts_at_progress_points_and_at_both_ends_equal_the_hand_written_loop(mode):
    """The loop runs in segments cut at the progress points (every 6th step here) and around the
    steps where inputs read 0; dropouts on those cuts, at t_0 and at the last point t_N, with a
    delay and zero_start, give the hand-written loop's rows, and progress sees every point."""
    dropout = (0, 5, 6, 7, 299, 300, 599, 600)
    seen = []
    res = simulate(_specs("PIDC"), STOP, mode=mode, delays={"plant.u": 3}, zero_start=True,
                   zero_inputs={k: ["controller.x", "controller.f"] for k in dropout},
                   progress=lambda k, n: seen.append(k))
    assert np.array_equal(res.data, _hand_loop("PIDC", mode, 3, True, set(dropout)))
    assert seen == list(range(0, 600, 6))


def _params(variant):
    with SspFolder(SSP_DIR) as folder:
        comps = folder.ssd(variant).components
        return comps["plant"].parameters, comps["controller"].parameters, comps["reference"].parameters


def test_one_step_of_delay_in_gauss_seidel_is_the_jacobi_master():
    assert np.array_equal(_run(delay=1).data[:, [0, 1, 3, 4, 5, 6, 7]],
                          _run(mode="jacobi").data[:, [0, 1, 3, 4, 5, 6, 7]])
    # and Jacobi with one more step is Gauss-Seidel with two: the plant sees the same commands
    assert np.array_equal(_run(mode="jacobi", delay=1).data[:, 3:], _run(delay=2).data[:, 3:])


def test_the_options_change_the_run_only_where_they_act():
    base = _run()
    kicked = _run(dropout=(300,))
    assert np.array_equal(kicked.data[:300], base.data[:300])   # nothing changes before the sample
    assert np.array_equal(kicked.data[300, 3:], base.data[300, 3:])  # the plant at t_300 neither
    assert kicked.column("controller.u")[300] != base.column("controller.u")[300]  # the command does
    # zero_start in Gauss-Seidel: the controller's first command differs, the plant's start does not
    z = _run(zero_start=True)
    assert z.data[0, 3] == base.data[0, 3] and z.column("controller.u")[0] != base.column("controller.u")[0]


def test_scenario_keys_reach_the_master():
    sc = from_dict({"stop_time": STOP, "metrics_window": [0.1, STOP], "command_delay": 2, "zero_start": True,
                    "dropout": [0.3], "mode": "jacobi"}, "test")
    res = simulate_scenario(sc)
    assert np.array_equal(res.data, _run(mode="jacobi", delay=2, zero_start=True, dropout=(300,)).data)
    assert res.meta["delays"] == {"plant.u": 2} and res.meta["zero_inputs"] == {300: ["controller.x", "controller.f"]}


@pytest.mark.parametrize("key,value,words", [
    ("command_delay", -1, "whole number of samples >= 0"), ("command_delay", 1.5, "whole number"),
    ("command_delay", True, "whole number"), ("zero_start", "yes", "true or false"),
    ("dropout", 0.3, "list of times"), ("dropout", [0.0005], "not a communication point"),
    ("dropout", [20.0], "not a communication point"), ("dropout", ["a"], "expected a number")])
def test_bad_timing_keys_name_the_key(key, value, words):
    with pytest.raises(ScenarioError, match=f"key '{key}'.*{words}"):
        from_dict({key: value}, "where.toml")


def test_bad_master_options_name_the_input():
    with pytest.raises(ValueError, match="delay of 'plant.u'"):
        simulate(_specs(), 0.01, delays={"plant.u": -1})
    from usmforce.cosim.master import SimulationError
    with pytest.raises(SimulationError, match="no wired input 'plant.v'"):
        simulate(_specs(), 0.01, delays={"plant.v": 1})
