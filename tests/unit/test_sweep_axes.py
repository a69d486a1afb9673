"""A sweep's runs are independent tables: an overlay axis that sets a table (setup = [{..., plant = {...}}]) and a
dotted axis into the same table (plant.seed) give every run its own value. (They once shared the overlay's
table, so every run of such a sweep ran with the last run's seed: identical rows reported as five seeds.)"""
from __future__ import annotations

from conftest import SCENARIO_DIR
from usmforce.batch.sweep import load_sweep
from usmforce.experiments.scenario import merge


def test_an_overlay_table_and_a_dotted_axis_into_it_give_each_run_its_own_values(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'base = "{SCENARIO_DIR / "paper" / "base.toml"}"\n'
                     '[axes]\nsetup = [{id = "a", variant = "PIDC", plant = {F_c = 0.2}},'
                     ' {id = "b", variant = "SMCC", plant = {F_c = 0.3}}]\n"plant.seed" = [0, 1, 2]\n')
    runs = load_sweep(sweep).runs
    got = sorted((r.raw["variant"], r.raw["plant"]["F_c"], r.raw["plant"]["seed"]) for r in runs)
    assert got == sorted((v, fc, seed) for v, fc in (("PIDC", 0.2), ("SMCC", 0.3)) for seed in (0, 1, 2))
    assert sorted((r.scenario.overrides["plant"]["seed"], r.params["plant.seed"]) for r in runs) == \
        sorted((s, s) for s in (0, 1, 2) for _ in range(2))


def test_merge_leaves_its_inputs_alone_and_shares_no_table_with_them():
    base, top = {"plant": {"m": 1.0}, "x": [1]}, {"plant": {"c": 2.0}, "reference": {"f": 0.5}}
    out = merge(base, top)
    assert out == {"plant": {"m": 1.0, "c": 2.0}, "x": [1], "reference": {"f": 0.5}}
    out["plant"]["m"] = out["reference"]["f"] = 9.0
    assert base == {"plant": {"m": 1.0}, "x": [1]} and top == {"plant": {"c": 2.0}, "reference": {"f": 0.5}}
