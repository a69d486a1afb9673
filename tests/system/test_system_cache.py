"""check-controller and compare from any folder: outside a build they use the system built once into the user's
private cache (usmforce.tools.system_cache), keyed by the version and a digest of the FMU sources."""
from __future__ import annotations

import os
import subprocess

import pytest

from conftest import FMU_DIR, ROOT, SSP_DIR
from usmforce import paths
from usmforce.cli import main
from usmforce.errors import UsmforceError
from usmforce.tools import system_cache


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """An empty working folder and an empty cache, USMF_SYSTEM_HOME unset (restored afterwards)."""
    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    monkeypatch.delenv(paths.SYSTEM_ENV, raising=False)
    yield work
    os.environ.pop(paths.SYSTEM_ENV, None)


def cached_home():
    from usmforce.version import __version__
    return paths.cache_dir() / f"system-{__version__}-{system_cache.digest()}"


def test_check_controller_from_an_empty_folder_uses_the_cached_system(elsewhere, capsys):
    home = cached_home()          # the checkout's build stands in for the one the cache would make
    home.mkdir(parents=True)
    (home / "ssp").symlink_to(SSP_DIR)
    (home / "fmus").symlink_to(FMU_DIR)
    (home / system_cache.DONE).touch()
    assert main(["check-controller", str(FMU_DIR / "native" / "PIDC.fmu")]) == 0
    assert "verdict: PASS" in capsys.readouterr().out
    assert os.environ[paths.SYSTEM_ENV] == str(home) and paths.ssp_dir() == home / "ssp"
    assert not any(elsewhere.iterdir())           # nothing written into the user's folder


def test_the_cached_system_is_built_once_and_a_failed_build_is_named(elsewhere, monkeypatch):
    calls = []

    def fake_build(cmd, cwd, stdout, stderr):
        calls.append((cmd[-1], cwd))
        return subprocess.CompletedProcess(cmd, 0 if len(calls) == 1 else 1)

    monkeypatch.setattr(system_cache.subprocess, "run", fake_build)
    home = system_cache.use_cached_system(echo=lambda *a: None)
    assert home == cached_home() and calls == [("build", home)] and (home / system_cache.DONE).is_file()
    os.environ.pop(paths.SYSTEM_ENV)
    assert system_cache.use_cached_system(echo=lambda *a: None) == home and len(calls) == 1   # built once
    os.environ.pop(paths.SYSTEM_ENV)
    (home / system_cache.DONE).unlink()
    with pytest.raises(UsmforceError, match=r"building the system into .* failed \(exit 1\); its output: .*build.log"):
        system_cache.use_cached_system(echo=lambda *a: None)


def test_a_folder_with_a_build_uses_its_own(monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.delenv(paths.SYSTEM_ENV, raising=False)
    assert system_cache.use_cached_system(echo=lambda *a: None) is None and paths.ssp_dir() == ROOT / "ssp"
