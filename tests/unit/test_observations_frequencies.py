"""A claim of the paper about every frequency cannot be shown by a suite that runs fewer: such observations say
"not measurable" (with the frequencies run) instead of "holds" from one frequency; with all three they are
decided as before."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from usmforce.experiments import paper
from usmforce.studies import observations as obs

E = {"BCITSMC": 0.0012, "ITSMC": 0.0020, "SMCC": 0.0026, "PIDC": 0.0027}   # N, a clear ranking


class Cells:
    """Table II cells of the four laws at `freqs`, Gauss-Seidel, five seeds each, spread 1 uN."""

    def __init__(self, freqs):
        self.freqs = list(freqs)

    def metric(self, table, label, mode, freq, name="e_rms"):
        if table != "table2" or label not in E or freq not in self.freqs or mode != "gauss-seidel":
            return []
        return [E[label] + 1e-6 * k for k in range(5)]

    def frequencies(self, table):
        return self.freqs if table == "table2" else []

    def modes(self):
        return ["gauss-seidel"]

    def get(self, table, label, mode, freq):   # the runs behind a cell (their series only feed the phase claims)
        n = len(self.metric(table, label, mode, freq))
        return [(f"{label}_{freq}_{k}", SimpleNamespace(overrides={"reference": {}}), {"window": [2.0, 10.0]})
                for k in range(n)]

    def series(self, run_id, force="plant.f"):
        t = np.arange(10001) * 1e-3
        return t, np.sin(t), np.zeros_like(t)


def verdicts(freqs) -> dict:
    return {o[0]: (o[2], o[3]) for o in obs.observe(Cells(freqs))}


RANKING = "Table II ranking in e_rms, gauss-seidel: BCITSMC < ITSMC < SMCC, PIDC at every frequency"
RATIO = "ITSMC's e_rms over BCITSMC's between 1.35 and 3 at every frequency (gauss-seidel)"


def test_one_frequency_cannot_show_a_claim_about_every_frequency():
    found = verdicts([0.5])
    assert found[RANKING][1] == found[RATIO][1] == obs.UNMEASURABLE
    assert found[RANKING][0].endswith("(run at 0.5 Hz only, not at 0.25, 1 Hz)")


def test_all_three_frequencies_decide_it():
    found = verdicts(paper.FREQUENCIES)
    assert found[RANKING][1] == obs.HOLDS and found[RATIO][1] == obs.HOLDS
    text = obs.render(obs.observe(Cells(paper.FREQUENCIES)))
    assert "not measurable" not in text
    assert '"not measurable": these runs cannot show it' in obs.render(obs.observe(Cells([0.5])))
