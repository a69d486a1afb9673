"""Two builds of the same sources give byte-identical FMUs (content-derived GUID, fixed zip
timestamps, a version attribute); the FMU still validates and runs as before."""
from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import tomllib
from conftest import ROOT

MODELS = ["ForceReference", "PIDC"]


def _build(dest: Path, epoch: str) -> None:
    # a fresh interpreter: pythonfmu cannot build in a process that has run one of its FMUs
    code = f"from pathlib import Path; from usmforce.tools.build import build; build(Path({str(dest)!r}), {MODELS!r})"
    env = dict(os.environ, SOURCE_DATE_EPOCH=epoch)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr


def test_two_builds_are_byte_identical_and_the_guid_is_the_content_hash(tmp_path):
    _build(tmp_path / "a", "31536000")
    _build(tmp_path / "b", "31536000")
    _build(tmp_path / "c", "31622400")     # one day later: other content, other GUID
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    for model in MODELS:
        a, b, c = (tmp_path / d / f"{model}.fmu" for d in "abc")
        assert a.read_bytes() == b.read_bytes(), model
        with zipfile.ZipFile(a) as zf:
            infos = zf.infolist()
            entries = [(i.filename, zf.read(i)) for i in infos]
        assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
        assert infos[0].filename == "modelDescription.xml"
        md = entries[0][1]
        root = re.search(rb"<fmiModelDescription[^>]*>", md).group(0).decode()
        assert f'version="{version}"' in root
        assert 'generationDateAndTime="1971-01-01T00:00:00Z"' in root
        guid = re.search(r'guid="([^"]*)"', root).group(1)
        # the documented rule, written out here: sha256 over (name, length, bytes) with guid=""
        h = hashlib.sha256()
        for name, data in entries:
            if name == "modelDescription.xml":
                data = data.replace(f'guid="{guid}"'.encode(), b'guid=""', 1)
            h.update(name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
        assert guid == "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"
        with zipfile.ZipFile(c) as zf:
            other = re.search(r'guid="([^"]*)"', zf.read("modelDescription.xml").decode()).group(1)
        assert other != guid
    v = subprocess.run([sys.executable, "-m", "usmforce.cli", "validate", *(str(tmp_path / "a" / f"{m}.fmu")
                                                                           for m in MODELS)],
                       capture_output=True, text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr


def test_two_archives_of_the_same_files_are_byte_identical(tmp_path):
    """The .ssp: the same SSDs, parameter sets and FMUs give the same bytes, whatever the files'
    modification times."""
    from usmforce.ssp.write import build_archive
    fmus = ROOT / "fmus"
    a = build_archive(fmus, tmp_path / "a")
    b = build_archive(fmus, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(b) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert "SystemStructure.ssd" in zf.namelist() and "resources/USMPlant.fmu" in zf.namelist()


def test_without_git_the_generation_date_is_that_of_the_shipped_sources(monkeypatch):
    """An installed wheel has no git checkout: the FMUs' generationDateAndTime is the newest modification time of
    the FMU-side sources (before: the zip epoch 1980-01-01, which `fmpy info` shows as the FMU's date)."""
    import datetime
    from usmforce import paths
    from usmforce.tools.reproducible import build_time
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    monkeypatch.setattr(paths, "CHECKOUT", None)
    newest = max(f.stat().st_mtime for folder in ("fmu_runtime", "plant_fmu", "controller_fmu")
                 for f in [*(ROOT / folder).glob("*.py"), *(ROOT / folder).glob("*.json")])
    want = datetime.datetime.fromtimestamp(int(newest), datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    assert build_time() == want and not want.startswith("1980")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "86400")
    assert build_time() == "1970-01-02T00:00:00Z"
