"""Contact metrics against closed forms: a first-order approach settles when its analytic
envelope enters the band; a force that reaches the band only in the run's last instants has not
been shown to settle."""
from __future__ import annotations

import math

import numpy as np

from usmforce.experiments.metrics import SETTLE_HOLD, contact


def test_first_order_approach_settles_at_the_analytic_time_and_overshoots_nothing():
    t = np.arange(0, 6001) * 1e-3
    tau, target, band = 0.2, 0.1, 0.005
    f = np.where(t >= 0.5, target * (1 - np.exp(-(t - 0.5) / tau)), 0.0)
    c = contact(t, f, np.full_like(t, target), band)
    expect = 0.5 - tau * math.log(band / target)          # |f - target| = band
    assert abs(c["settling_time"] - expect) <= 1e-3        # within one sample
    assert c["overshoot"] == 0.0 and c["contact_time"] == 0.501


def test_a_force_inside_the_band_only_at_the_end_has_not_settled():
    t = np.arange(0, 6001) * 1e-3
    target = 0.1
    f = target + 0.02 * np.sin(2 * np.pi * 100 * t)        # a 20 mN oscillation ...
    late = t >= t[-1] - 0.5 * SETTLE_HOLD
    f[late] = target                                       # ... that stops just before the end
    assert contact(t, f, np.full_like(t, target), 0.005)["settling_time"] is None
    f[t >= t[-1] - 2 * SETTLE_HOLD] = target               # stopping a whole second before: settled
    assert contact(t, f, np.full_like(t, target), 0.005)["settling_time"] == 5.0
