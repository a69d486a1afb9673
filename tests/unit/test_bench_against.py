"""`usmforce bench --against REF`'s logic (benchmarks/against.py, benchmarks/side.py): the REF check, the
worktree's package links, the ratio tables from given numbers. Nothing here is timed."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from benchmarks.against import AgainstError, link_packages, ratio_rows, render, resolve
from benchmarks.side import FLOOR, NATIVE, SETUP, derived_ratios

ROOT = Path(__file__).resolve().parents[2]
needs_git = pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(),
                               reason="needs git and a git checkout")


def test_bench_ratio_rows_per_round_min_median_max_for_routes_both_sides_have():
    now = {"a": [1.0, 2.0, 3.0], "b": [1.0, 1.0, 1.0], "only now": [1.0]}
    ref = {"a": [2.0, 2.0, 2.0], "b": [0.5, 1.0, 2.0], "only ref": [1.0]}
    rows = dict(ratio_rows(now, ref))
    assert rows == {"a": (0.5, 1.0, 1.5), "b": (0.5, 1.0, 2.0)}


def test_bench_derived_ratios_stepping_only_subtracts_the_set_up_round_by_round():
    t = {NATIVE: [4.0, 6.0], SETUP: [1.0, 2.0], FLOOR: [3.0, 2.0]}
    d = derived_ratios(t)
    assert d["native compiled / floor"] == [4.0 / 3.0, 3.0]
    assert d["native stepping only (run - set-up) / floor"] == [1.0, 2.0]
    assert "libcosim / native master (Jacobi, compiled)" not in d   # no libcosim route on either side


def test_bench_against_render_shows_ratios_one_sided_routes_and_rows():
    now = {NATIVE: [2.0, 2.0, 2.0], SETUP: [0.5, 0.5, 0.5], FLOOR: [1.0, 1.0, 1.0], "new route": [1.0] * 3}
    ref = {NATIVE: [1.0, 1.0, 1.0], SETUP: [0.5, 0.5, 0.5], FLOOR: [1.0, 1.0, 1.0]}
    d = {"ref": "v1", "ref_commit": "0123456789abcdef", "now_commit": "fedcba9", "rounds": 3, "date": "today",
         "times": {"now": now, "ref": ref}, "derived": {"now": derived_ratios(now), "ref": derived_ratios(ref)},
         "rows": {"now": {"sha256": "x", "differ": []}, "ref": {"sha256": "y", "differ": ["native FMUs, python loop"]}},
         "notes": {"now": [], "ref": ["(no libcosim route: no libcosimpy)"]}}
    text = render(d)
    assert f"| {NATIVE} | 2000.0 ms | 1000.0 ms | 2.00 | **2.00** | 2.00 |" in text
    assert f"| {FLOOR} | 1000.0 ms | 1000.0 ms | 1.00 | **1.00** | 1.00 |" in text
    assert "new route (now)" in text                                 # not compared, but named
    assert "| native stepping only (run - set-up) / floor | 1.50 / 1.50 / 1.50 | 0.50 / 0.50 / 0.50 | 3.00 |" in text
    assert "different in the two" in text and "REF: ['native FMUs, python loop']" in text
    assert "ref: (no libcosim route" in text


def test_bench_against_refuses_a_tree_without_git(tmp_path):
    if shutil.which("git") is None:
        with pytest.raises(AgainstError, match="needs git"):
            resolve(tmp_path, "HEAD")
        return
    with pytest.raises(AgainstError, match="not a git checkout"):
        resolve(tmp_path, "HEAD")


@needs_git
@pytest.mark.parametrize("ref", ["no-such-branch-or-tag", "0" * 40, "-h"])
def test_bench_against_refuses_a_ref_that_does_not_exist(ref):
    with pytest.raises(AgainstError, match="commit, tag or branch"):
        resolve(ROOT, ref)


@needs_git
def test_bench_against_resolves_a_ref_to_its_commit():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD~1"], capture_output=True, text=True).stdout.strip()
    assert resolve(ROOT, "HEAD~1") == head


def test_bench_against_links_the_packages_pyproject_maps(tmp_path):
    (tmp_path / "usmforce").mkdir()
    for folder in ("plant_fmu", "fmu_runtime"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "scenarios").mkdir()    # data, not a package: no link
    (tmp_path / "pyproject.toml").write_text('[tool.setuptools.package-dir]\n"usmforce.plant" = "plant_fmu"\n'
                                             '"usmforce.runtime" = "fmu_runtime"\n"usmforce.scenarios" = "scenarios"\n')
    (tmp_path / "usmforce" / "runtime").symlink_to(Path("..") / "fmu_runtime")   # already there: kept
    made = link_packages(tmp_path)
    assert made == [tmp_path / "usmforce" / "plant"]
    assert (tmp_path / "usmforce" / "plant" / "__init__.py").is_file()
    assert not (tmp_path / "usmforce" / "scenarios").exists()
