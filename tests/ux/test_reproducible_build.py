"""Two builds of the same sources give byte-identical FMUs (content-derived GUID, fixed zip timestamps, a version
attribute), one test per FMI version: FMI 2.0 (the pythonfmu and the native flavour) and FMI 3.0. The checkout's
build (`usmforce build`, with its stamp) is the first of the two builds (conftest.assert_same_build). Marked
`platform`: the native builds cross-compile the win64 (and FMI 3.0's aarch64-linux) binaries."""
from __future__ import annotations

import datetime
import hashlib
import os
import re
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import pytest
import tomllib
from conftest import FMU_DIR, ROOT, assert_same_build, build_stamp
from usmforce.builder import native, versions

MODELS = ["ForceReference", "PIDC"]


def _build(dest: Path, stamp: str, models=MODELS) -> None:
    """The pythonfmu build of `models` with the generationDateAndTime `stamp` (as SOURCE_DATE_EPOCH), in a fresh
    interpreter: pythonfmu cannot build in a process that has run one of its FMUs."""
    epoch = int(datetime.datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=datetime.timezone.utc).timestamp())
    code = f"from pathlib import Path; from usmforce.builder.pythonfmu_flavour import build; build(Path({str(dest)!r}), {models!r})"
    env = dict(os.environ, SOURCE_DATE_EPOCH=str(epoch))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr


@pytest.mark.platform
def test_fmi2_builds_of_both_flavours_are_byte_identical_and_the_guid_is_the_content_hash(tmp_path):
    stamp = build_stamp(FMU_DIR / "PIDC.fmu")
    _build(tmp_path / "a", stamp)
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    for model in MODELS:
        a = tmp_path / "a" / f"{model}.fmu"
        assert_same_build(a, FMU_DIR / f"{model}.fmu")
        with zipfile.ZipFile(a) as zf:
            infos = zf.infolist()
            entries = [(i.filename, zf.read(i)) for i in infos]
        assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
        assert infos[0].filename == "modelDescription.xml"
        md = entries[0][1]
        root = re.search(rb"<fmiModelDescription[^>]*>", md).group(0).decode()
        assert f'version="{version}"' in root
        assert f'generationDateAndTime="{stamp}"' in root
        guid = re.search(r'guid="([^"]*)"', root).group(1)
        # the documented rule, written out here: sha256 over (name, length, bytes) with guid=""
        h = hashlib.sha256()
        for name, data in entries:
            if name == "modelDescription.xml":
                data = data.replace(f'guid="{guid}"'.encode(), b'guid=""', 1)
            h.update(name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
        assert guid == "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"
    _build(tmp_path / "c", "1971-01-02T00:00:00Z", ["PIDC"])     # another day: other content, other GUID
    with zipfile.ZipFile(tmp_path / "c" / "PIDC.fmu") as zf:
        other = re.search(r'guid="([^"]*)"', zf.read("modelDescription.xml").decode()).group(1)
    with zipfile.ZipFile(FMU_DIR / "PIDC.fmu") as zf:
        assert other != re.search(r'guid="([^"]*)"', zf.read("modelDescription.xml").decode()).group(1)
    v = subprocess.run([sys.executable, "-m", "usmforce.cli", "validate", *(str(tmp_path / "a" / f"{m}.fmu")
                                                                           for m in MODELS)],
                       capture_output=True, text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr
    shipped = FMU_DIR / "native" / "ForceReference.fmu"      # the native flavour
    assert_same_build(native.build(versions.FMI2, tmp_path / "n", only=["ForceReference"], stamp=build_stamp(shipped))[0],
                      shipped)


@pytest.mark.platform
def test_fmi3_builds_are_byte_identical_and_a_missing_cross_compiler_is_skipped(tmp_path, monkeypatch):
    shipped = FMU_DIR / "fmi3" / "PIDC.fmu"
    stamp = build_stamp(shipped)
    one = native.build(versions.FMI3, tmp_path / "a", ["PIDC"], stamp=stamp)[0]
    assert_same_build(one, shipped)
    with zipfile.ZipFile(one) as zf:
        names = zf.namelist()
    assert names[0] == "modelDescription.xml" and "sources/buildDescription.xml" in names
    assert "binaries/x86_64-linux/PIDC.so" in names
    host = versions.find_compiler
    monkeypatch.setattr(versions, "find_compiler", lambda t: host(t) if t is versions.HOST else None)
    assert [p.name for p in versions.FMI3.platforms()] == ["x86_64-linux"]
    missing = versions.FMI3.missing()
    assert [line.split()[0] for line in missing] == ["aarch64-linux", "x86_64-windows"]
    assert "aarch64-linux-gnu-gcc not found" in missing[0] and "x86_64-w64-mingw32-gcc not found" in missing[1]
    with zipfile.ZipFile(native.build(versions.FMI3, tmp_path / "c", ["PIDC"], stamp=stamp)[0]) as zf:
        assert sorted({n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/")}) == ["x86_64-linux"]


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
    from usmforce.builder.reproducible import build_time
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    monkeypatch.setattr(paths, "CHECKOUT", None)
    newest = max(f.stat().st_mtime for folder in ("fmu_runtime", "plant_fmu", "controller_fmu")
                 for f in [*(ROOT / folder).glob("*.py"), *(ROOT / folder).glob("*.json")])
    want = datetime.datetime.fromtimestamp(int(newest), datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    assert build_time() == want and not want.startswith("1980")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "86400")
    assert build_time() == "1970-01-02T00:00:00Z"
