"""Writing results so that a file or folder that exists is whole, and the run table format (CSV).

- `atomic_write_text` / `atomic_write_bytes`: write under a temporary name beside the target, then
  rename (a reader sees the old file or the new one, never half of one);
- `write_folder`: a folder of files written under a temporary name, then renamed into place
  (`replace_folder` swaps it with an existing one: the old one is removed only after the rename);
- `write_csv` / `read_csv`: the time series format of every run (FMPy-style CSV: quoted header,
  "time" first, %.17g, which round-trips a double exactly);
- `named`: an OSError of a failed write (disk full) carries no file name; inside `named(path)` it gets
  `path`, so that the message the user sees names where it happened.
"""
from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def named(path):
    """Give an OSError raised inside without a file name (a write() that failed: ENOSPC, EIO) `path` as its own."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with named(path):
        tmp.write_bytes(data)
    tmp.replace(path)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def replace_folder(tmp: Path, final: Path) -> None:
    """Rename the complete folder `tmp` to `final`, replacing a folder of that name."""
    old = final.with_name(f".{final.name}.old")
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def write_folder(parent: Path, name: str, files: dict) -> Path:
    """parent/name/ holding `files` (file name -> bytes), written whole or not at all."""
    tmp = Path(parent) / f".{name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    final = Path(parent) / name
    try:
        with named(final):
            for fname, data in files.items():
                (tmp / Path(fname).name).write_bytes(data)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    replace_folder(tmp, final)
    return final


def write_csv(path, names, data) -> None:
    """A run's rows as CSV (a path or an open text file)."""
    header = ",".join(f'"{n}"' for n in names)
    with named(path if isinstance(path, (str, Path)) else getattr(path, "name", None)):
        np.savetxt(path, data, delimiter=",", fmt="%.17g", header=header, comments="")


def read_csv(path: Path):
    """(names, data) of a CSV written by write_csv."""
    with open(path) as fh:
        names = [n.strip('"') for n in fh.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return names, data
