"""Archives: extracting an .fmu or .ssp never writes outside its temporary folder, and the folder is
removed. Crafted zips carry one extra entry that points outside ('..', absolute, Windows forms);
such an archive is refused as a whole before anything is extracted."""
from __future__ import annotations

import tempfile
import zipfile

import pytest

from faultkit import BASE, ROOT, leftovers, one_clear_line, with_entry
from usmforce.cli import main
from usmforce.fmi.fmu import FmuError, safe_extract

ESCAPES = ["../escaped.txt", "sub/../../escaped.txt", "..\\escaped.txt", "C:escaped.txt"]


@pytest.mark.parametrize("entry", ESCAPES + ["ABSOLUTE"])
def test_safe_extract_refuses_entries_leaving_the_folder(tmp_path, entry):
    outside = tmp_path / "outside"
    outside.mkdir()
    if entry == "ABSOLUTE":
        entry = str(outside / "escaped.txt")
    src = tmp_path / "good.zip"
    with zipfile.ZipFile(src, "w") as zf:
        zf.writestr("modelDescription.xml", "<x/>")
    bad = with_entry(src, tmp_path / "bad.zip", entry)
    dest = outside / "dest"
    dest.mkdir()
    with pytest.raises(FmuError, match=r"would be written outside the extraction folder; refused"):
        safe_extract(bad, dest)
    assert list(dest.iterdir()) == []                     # refused before anything was written
    assert sorted(p.name for p in outside.iterdir()) == ["dest"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.zip", "good.zip", "outside"]
    safe_extract(src, dest)                               # the same archive without the entry is fine
    assert (dest / "modelDescription.xml").read_text() == "<x/>"


@pytest.mark.parametrize("kind", ["dotdot", "absolute"])
def test_crafted_controller_fmu_is_refused_and_leaves_nothing(tmp_path, capsys, monkeypatch, kind):
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    target = private / "escaped_fmu.txt"        # where '../escaped_fmu.txt' from private/usmforce_x/ lands
    entry = "../escaped_fmu.txt" if kind == "dotdot" else str(target)
    fmu = with_entry(ROOT / "fmus" / "ITSMC.fmu", tmp_path / "crafted.fmu", entry)
    sc = tmp_path / "crafted.toml"
    sc.write_text(f'base = "{BASE}"\nstop_time = 0.2\nmetrics_window = [0.0, 0.2]\ncontroller_fmu = "{fmu}"\n')
    code = main(["run", str(sc), "--out", str(tmp_path / "res")])
    err = one_clear_line(capsys.readouterr().err)
    assert code == 2
    assert f"{fmu}: entry {entry!r} would be written outside the extraction folder; refused" in err
    assert not target.exists()
    assert leftovers(private) == [] and list(private.iterdir()) == []


def test_crafted_ssp_archive_is_refused_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    ssp = with_entry(ROOT / "ssp" / "usmforce.ssp", tmp_path / "crafted.ssp", "../escaped_ssp.txt")
    sc = tmp_path / "crafted_ssp.toml"
    sc.write_text(f'base = "{BASE}"\nstop_time = 0.2\nmetrics_window = [0.0, 0.2]\nsystem = "{ssp}"\n')
    code = main(["run", str(sc), "--out", str(tmp_path / "res")])
    err = one_clear_line(capsys.readouterr().err)
    assert code == 2
    assert f"{ssp}: entry '../escaped_ssp.txt' would be written outside the extraction folder; refused" in err
    assert list(private.iterdir()) == []


def test_good_ssp_archive_run_removes_every_temporary_folder(tmp_path, capsys, monkeypatch):
    """A complete run from the .ssp archive: 1 SSP + 3 FMU extraction folders, all gone after."""
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    made = []
    real_mkdtemp = tempfile.mkdtemp

    def counting_mkdtemp(*args, **kwargs):
        path = real_mkdtemp(*args, **kwargs)
        made.append(path)
        return path

    monkeypatch.setattr(tempfile, "mkdtemp", counting_mkdtemp)
    sc = tmp_path / "from_archive.toml"
    sc.write_text(f'base = "{BASE}"\nstop_time = 0.1\nmetrics_window = [0.0, 0.1]\n'
                  f'system = "{ROOT / "ssp" / "usmforce.ssp"}"\n')
    assert main(["run", str(sc), "--out", str(tmp_path / "res")]) == 0, capsys.readouterr().err
    assert sorted(p.rsplit("/", 1)[-1].split("_")[1] for p in made) == ["controller", "plant", "reference", "ssp"]
    assert leftovers(private) == []
    assert (tmp_path / "res" / "from_archive" / "metrics.json").is_file()
