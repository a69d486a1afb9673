"""A build removes the FMUs of controllers that no longer exist, and only those (usmforce.builder.pythonfmu_flavour.remove_stale)."""
from __future__ import annotations

import zipfile

from usmforce.builder.pythonfmu_flavour import remove_stale


def _fmu(path, entry):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr(entry, "")


def test_stale_project_fmus_go_foreign_and_current_ones_stay(tmp_path):
    _fmu(tmp_path / "OLDLAW.fmu", "resources/_usmf_OLDLAW/__init__.py")      # ours, its law removed
    _fmu(tmp_path / "BCITSMC.fmu", "resources/_usmf_BCITSMC/__init__.py")    # ours, built now
    _fmu(tmp_path / "Foreign.fmu", "modelDescription.xml")                   # someone else's
    (tmp_path / "broken.fmu").write_bytes(b"not a zip")
    removed = remove_stale(tmp_path, {"BCITSMC.fmu"})
    assert [p.name for p in removed] == ["OLDLAW.fmu"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["BCITSMC.fmu", "Foreign.fmu", "broken.fmu"]
