"""The measured observations' building blocks against cases whose answer is known by construction."""
from __future__ import annotations

import numpy as np
import pytest

from usmforce.plant.reference import ForceReference
from usmforce.studies.observations import (FAILS, HOLDS, OPEN, PHASES, largest_error_phase, less, phase,
                                           plateau_amplitude)


def scurve(t, frequency, amplitude=0.1, t_start=0.0):
    ref = ForceReference({"frequency": frequency, "amplitude": amplitude, "t_start": t_start})
    return np.array([ref.value(x) for x in t])


@pytest.mark.parametrize("t_start", [0.0, 0.3])
def test_phase_follows_the_reference_definition(t_start):
    f = 0.5
    t = t_start + np.array([0.1, 0.6, 1.1, 1.6, 2.1]) / (4 * f) * 2.0   # quarter periods 0.2, 1.2, 2.2, 3.2, 4.2
    assert [PHASES[i] for i in phase(t, f, t_start)] == ["rise", "plateau", "fall", "low hold", "rise"]
    # and where the reference itself is flat or moving: plateau at its top, low hold at the preload
    tt = np.arange(0.0, 10.0, 1e-3) + t_start
    r = scurve(tt, f, t_start=t_start)
    ph = phase(tt, f, t_start)
    assert np.all(r[ph == 1] == pytest.approx(0.15)) and np.all(r[ph == 3] == pytest.approx(0.05))


@pytest.mark.parametrize("where,expected", [(0.1, "rise"), (0.35, "plateau"), (0.6, "fall"), (0.9, "low hold")])
def test_largest_error_phase_finds_a_planted_error(where, expected):
    f = 1.0
    t = np.arange(0.0, 10.0 + 5e-4, 1e-3)
    r = scurve(t, f)
    meas = r + 1e-4 * np.sin(37 * t)            # small error everywhere
    k = np.searchsorted(t, 5.0 + where)
    meas[k] += 3e-3                              # the largest, in a known phase
    assert largest_error_phase(t, meas, r, (2.0, 10.0), f) == expected
    meas[np.searchsorted(t, 1.0 + where)] += 1.0   # outside the window: ignored
    assert largest_error_phase(t, meas, r, (2.0, 10.0), f) == expected


def test_plateau_amplitude_is_the_step_the_signal_makes():
    t = np.arange(0.0, 10.0 + 5e-4, 1e-3)
    assert plateau_amplitude(t, scurve(t, 1.0, amplitude=0.088), (2.0, 10.0), 1.0) == pytest.approx(0.088, rel=1e-12)
    # a window with a plateau but no low hold (0.3-0.6 s at 1 Hz): not measurable, not a NaN
    assert plateau_amplitude(t, scurve(t, 1.0, amplitude=0.088), (0.3, 0.6), 1.0) is None
    assert plateau_amplitude(t, scurve(t, 1.0) + 0.02, (2.0, 10.0), 1.0) == pytest.approx(0.1, rel=1e-12)


def test_less_is_decided_only_beyond_the_spread():
    assert less([1.0, 1.1, 1.2], [2.0, 2.1, 2.2]) == HOLDS
    assert less([2.0, 2.1, 2.2], [1.0, 1.1, 1.2]) == FAILS
    assert less([1.0, 1.4, 1.8], [1.5, 1.9, 2.3]) == OPEN     # one-sigma intervals overlap


def testmajority_of_the_seeds_decides_the_phase_observation():
    from usmforce.studies.observations import majority
    assert majority({"rise": 3, "plateau": 2}, ("rise",)) == HOLDS
    assert majority({"rise": 2, "plateau": 2, "fall": 1}, ("rise",)) == FAILS
    assert majority({"rise": 2, "fall": 1, "plateau": 3}, ("rise", "fall")) == OPEN
