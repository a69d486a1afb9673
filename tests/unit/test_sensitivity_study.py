"""The sensitivity study's definition (usmforce.studies.sensitivity) expands to the runs it documents.

Checked against the plant's and the controllers' own variable tables (the defaults a scale multiplies)
and against the ideal run's resolved parameters: every feature row differs from the ideal only in the
feature's own parameters (and the seed), every other effect is off, the nominal model matches the plant.
Needs the built system (ssp/), like every run.
"""
from __future__ import annotations

import re

import pytest

from usmforce.controllers.common import common_parameters
from usmforce.experiments.scenario import ScenarioError
from usmforce.plant.stage import PARAMETERS
from usmforce.studies import sensitivity
from usmforce.studies.robust import resolved_parameters

PLANT_DEFAULT = {v.name: v.start for v in PARAMETERS}
NOMINAL_DEFAULT = {v.name: v.start for v in common_parameters()}
OFF = ("F_c", "F_s", "f_h_max", "f_d_max", "tau_u", "u_db", "f_filter", "f_noise", "x_resolution")


@pytest.fixture(scope="module")
def expanded(ssp_folder):
    study = sensitivity.load_study()
    sweep, rows = sensitivity.build(study, [("PIDC", {"variant": "PIDC"})])
    specs = {}
    for run in sweep.runs:
        if run.params["mode"] == "gauss-seidel":
            values = resolved_parameters(run.scenario)
            specs[run.params["case"]] = (values["plant"], values["controller"])
    return study, sweep, rows["PIDC"], specs


def test_every_row_and_seed_runs_in_every_order(expanded):
    study, sweep, rows, _ = expanded
    assert [r.feature for r in rows[:2]] == ["ideal", "default"]
    assert [(r.feature, r.scale) for r in rows[2:]] == [(f.id, s) for f in study.features for s in f.scales]
    seeded = {"default", "noise", "disturbance"}
    for row in rows:
        assert len(row.cases) == (len(study.seeds) if row.feature in seeded else 1), row.feature
    ids = [c.id for r in rows for c in r.cases]
    assert len(sweep.runs) == len(ids) * len(study.orders)
    assert {(r.params["case"], r.params["mode"]) for r in sweep.runs} == {(i, o) for i in ids for o in study.orders}


def test_the_ideal_plant_has_every_effect_off_and_the_nominal_model_of_the_plant(expanded):
    _, _, _, specs = expanded
    plant, ctrl = specs["ideal"]
    assert all(plant[name] == 0.0 for name in OFF)
    assert (ctrl["m_n"], ctrl["c_n"], ctrl["k_n"], ctrl["b_n"]) == (plant["m"], plant["c"], plant["k"], plant["b"])
    default_plant, default_ctrl = specs["default_seed1"]
    assert default_plant["seed"] == 1
    assert all(default_plant[name] == PLANT_DEFAULT[name] for name in OFF)
    assert all(default_ctrl[n] == NOMINAL_DEFAULT[n] for n in ("m_n", "c_n", "k_n", "b_n"))


def test_each_feature_alone_differs_from_the_ideal_only_in_its_parameters_scaled_from_the_default(expanded):
    study, _, rows, specs = expanded
    ideal = specs["ideal"]
    features = {f.id: f for f in study.features}
    for row in rows[2:]:
        feat = features[row.feature]
        for case in row.cases:
            for comp, got, base in zip(("plant", "controller"), specs[case.id], ideal):
                changed = {k for k in got if got[k] != base[k]}
                own = {p.partition(".")[2] for p in feat.parameters if p.startswith(comp + ".")}
                assert changed <= own | ({"seed"} if comp == "plant" else set()), (case.id, changed)
                for name in own:
                    off = base[name]
                    on = feat.on.get(f"{comp}.{name}",
                                     PLANT_DEFAULT[name] if comp == "plant" else NOMINAL_DEFAULT[name])
                    assert got[name] == pytest.approx(off + row.scale * (on - off), rel=1e-12, abs=1e-15)
    friction4, _ = specs["friction_x4"]
    assert (friction4["F_c"], friction4["F_s"]) == (4 * PLANT_DEFAULT["F_c"], 4 * PLANT_DEFAULT["F_s"])
    assert specs["dead_band_x2"][0]["u_db"] == 1.0          # the file's `on`: 0.5 V at scale 1
    assert specs["noise_x2_seed2"][0]["f_noise"] == 2 * PLANT_DEFAULT["f_noise"]
    assert specs["noise_x2_seed2"][0]["seed"] == 2


STUDY = '''base = "{base}"
seeds = [0, 1]
seeded = ["plant.f_noise"]
[ideal]
plant = {{ f_noise = 0.0 }}
[[feature]]
id = "bad"
{body}
'''


@pytest.mark.parametrize("body,words", [
    ('parameters = ["plant.F_x"]', "feature 'bad': parameters: 'plant.F_x': the system has no such"),
    ('parameters = ["F_c"]', "feature 'bad': parameters: 'F_c': write parameters as 'plant.<name>'"),
    ('parameters = ["plant.F_c"]\nscale = [2.0]', "feature 'bad': unknown key 'scale'"),
    ('parameters = ["plant.F_c"]\nscales = [0.0]', "feature 'bad': key 'scales': a non-empty list of positive"),
    ('parameters = ["plant.u_db"]', "feature 'bad': its parameters are the same on the ideal and the default"),
    ('parameters = ["plant.F_c"]\non = { "plant.F_s" = 1.0 }', "on: 'plant.F_s' is not one of the feature's"),
])
def test_a_bad_study_file_names_the_field(tmp_path, ssp_folder, body, words):
    from conftest import SCENARIO_DIR
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(base=SCENARIO_DIR / "paper" / "base.toml", body=body))
    with pytest.raises(ScenarioError, match=re.escape(words)) as err:
        sensitivity.build(sensitivity.load_study(path), [("PIDC", {"variant": "PIDC"})])
    assert str(path) in str(err.value)


def test_an_unknown_ideal_parameter_is_named(tmp_path, ssp_folder):
    from conftest import SCENARIO_DIR
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(base=SCENARIO_DIR / "paper" / "base.toml", body='parameters = ["plant.F_c"]')
                    .replace("f_noise = 0.0", "f_nois = 0.0"))
    with pytest.raises(ScenarioError, match=r"ideal\.plant: 'plant\.f_nois': the system has no such"):
        sensitivity.build(sensitivity.load_study(path), [("PIDC", {"variant": "PIDC"})])
