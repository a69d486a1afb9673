"""The machine's I/O answers (no permission, disk full) are user errors naming the path (exit 3), not bugs
(exit 4), and the results finished before are kept (docs/errors.md). Before: `internal error (a bug):
OSError: [Errno 28] No space left on device`, exit 4."""
from __future__ import annotations

import json

import pytest

from faultkit import cli, one_clear_line, small_tmpfs


def test_a_results_folder_without_permission_is_named(tmp_path):
    """/sys refuses every new folder, also to root (EPERM): the run names the folder it could not make."""
    p = cli("run", "paper/base", "--stop-time", "0.05", "--out", "/sys/usmforce_results", tmpdir=tmp_path / "tmp")
    assert p.returncode == 3, p.stderr
    line = one_clear_line(p.stderr)
    assert line.startswith("usmforce run: error: /sys/usmforce_results") and "[EPERM]" in line, line
    assert "results finished before are kept" in line


@pytest.fixture
def full_disk(tmp_path):
    """A 512 KiB tmpfs: room for a short run with its figure, not for a 10 s time series (mounting needs root)."""
    with small_tmpfs(tmp_path / "full", "512k") as where:
        yield where


def test_a_full_disk_is_named_and_the_runs_before_are_kept(tmp_path, full_disk):
    first = cli("run", "paper/base", "--stop-time", "0.05", "--out", full_disk, tmpdir=tmp_path / "tmp")
    assert first.returncode == 0, first.stderr
    kept = json.loads((full_disk / "base" / "metrics.json").read_text())
    p = cli("run", "paper/base", "--stop-time", "10", "--name", "long", "--out", full_disk, tmpdir=tmp_path / "tmp")
    assert p.returncode == 3, p.stderr
    line = one_clear_line(p.stderr)
    assert line.startswith(f"usmforce run: error: {full_disk}/") and "No space left on device [ENOSPC]" in line, line
    assert json.loads((full_disk / "base" / "metrics.json").read_text()) == kept
    assert not (full_disk / "long").exists()
