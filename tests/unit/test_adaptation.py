"""What the adaptive gain K_s^ of (33)/(41) does with the gain sets the project ships (docs/controllers.md,
"The adaptive gain in practice"): BCITSMC's reaches its projection bound K_s_max within the first 0.1 s and
stays there (in effect a constant switching gain), ITSMC's moves by a fraction of its bound with the FMUs'
robust defaults (nearly inert: the law runs on K_s0) and reaches its bound within the run with the paper gain
set (its K_s0 is searched by the tuner). Measured on the paper's Table II scenario at 0.5 Hz, Gauss-Seidel, on
the Python cores; the increments follow (33)/(41) in the code's form gamma k_1/m_n |s| (recomputed here)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENARIO_DIR
from usmforce.batch.tasks import loop_spec
from usmforce.controllers import LAWS
from usmforce.cosim import cores
from usmforce.experiments.scenario import load
from usmforce.ssp.read import read_ssv


def k_s_trace(law: str, gains: dict):
    """(parameters, K_s^ after each step, the adapted signal at each step) of a 10 s Table II run."""
    sc = load(SCENARIO_DIR / "paper" / "base.toml")
    sc.variant = law
    spec = loop_spec(sc)
    cls = LAWS[law]
    K, s, made = [], [], []
    orig_init = cls.__init__

    def init(self, *a, **k):
        orig_init(self, *a, **k)
        made.append(self)

    orig_adapt = cls.adapt

    def adapt(self, h):
        s.append(getattr(self, self.ADAPTED_BY))
        orig_adapt(self, h)
        K.append(self.K_s_hat)

    p = dict(spec["law"], **gains)
    mp = pytest.MonkeyPatch()
    with mp.context() as m:
        m.setattr(cls, "__init__", init)
        m.setattr(cls, "adapt", adapt)
        cores.simulate_cores(law, spec["plant"], p, spec["reference"], spec["stop"], spec["step"])
    return made[0].p, np.array(K), np.array(s)


def paper_set(law: str) -> dict:
    return read_ssv(SCENARIO_DIR / "tuned" / "paper" / f"{law}.ssv")


@pytest.mark.parametrize("gains", ["defaults", "paper"])
def test_bcitsmcs_adaptive_gain_sits_at_its_bound_after_the_start(gains):
    p, K, _ = k_s_trace("BCITSMC", {} if gains == "defaults" else paper_set("BCITSMC"))
    assert np.all(K[100:] == p["K_s_max"])       # from 0.1 s on: the projection bound (41)


def test_itsmcs_adaptive_gain_is_nearly_inert_with_the_defaults_and_active_with_the_paper_set():
    p, K, s = k_s_trace("ITSMC", {})
    assert K[-1] - p["K_s0"] < 0.1 * (p["K_s_max"] - p["K_s0"])    # moved by < 10 % of its range in 10 s
    # the increments are (41) in the code's form h gamma k_1/m_n |sigma| wherever the projection is inactive
    inc = np.diff(np.concatenate(([p["K_s0"]], K)))
    free = K < p["K_s_max"]
    np.testing.assert_allclose(inc[free], (1e-3 * p["gamma"] * p["k_1"] / p["m_n"] * np.abs(s))[free],
                               rtol=1e-9, atol=1e-15)
    q, Kq, _ = k_s_trace("ITSMC", paper_set("ITSMC"))
    assert Kq[-1] == q["K_s_max"] and Kq[0] < 0.5 * q["K_s_max"]   # it adapts up to its bound within the run
