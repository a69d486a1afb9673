"""Writing results so that a file or folder that exists is whole, and the run table format (CSV).

- `atomic_write_text` / `atomic_write_bytes`: write under a temporary name beside the target, then
  rename (a reader sees the old file or the new one, never half of one);
- `write_folder`: a folder of files written under a temporary name of its own process
  (`partial_folder`: `.NAME.partial-<pid>-<random>`), then renamed into place (`replace_folder` swaps
  it with an existing one: the old one is removed only after the rename);
- `MARKER`: every results folder the project writes holds this file; `replace_folder` and
  `remove_folder` never remove a folder without it (a folder of the user's that happens to have a
  run's name is refused, not deleted);
- `results_lock`: the one lock of a results folder, taken by every writer (run, suite, batch, robust,
  sensitivity, tune): two processes never write into the same results at once;
- `write_csv` / `read_csv`: the time series format of every run (FMPy-style CSV: quoted header,
  "time" first, %.17g, which round-trips a double exactly);
- `named`: an OSError of a failed write (disk full) carries no file name; inside `named(path)` it gets
  `path`, so that the message the user sees names where it happened.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import socket
import stat
import time
from pathlib import Path

import numpy as np

from usmforce.errors import ResultsFolderError
from usmforce.paths import check_name

#: the file that marks a folder as written by usmforce (the only folders it ever replaces or removes)
MARKER = ".usmforce"
_MARKER_TEXT = ("written by usmforce: a results folder; usmforce replaces or removes only folders that hold "
                "this file\n")


@contextlib.contextmanager
def named(path):
    """Give an OSError raised inside without a file name (a write() that failed: ENOSPC, EIO) `path` as its own."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise


def not_regular(path) -> str | None:
    """Why `path` cannot be read as a file (None: it is a regular file), found with stat, before anything opens
    it (opening a FIFO waits for a writer; a device never ends): "no such file", "is a folder, not a file", "not
    a regular file (a FIFO)" (a device, a socket), "a loop of symbolic links", ... Every file a command reads
    is checked so (scenario files, SSDs, .ssv sets, FMUs, archives)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "no such file"
    except NotADirectoryError:
        return "no such file (a part of its path is a file)"
    except OSError as exc:
        return "a loop of symbolic links" if exc.errno == errno.ELOOP else f"cannot be read ({exc.strerror})"
    except ValueError:                 # a NUL in the path
        return "not a file name (it holds a NUL character)"
    if stat.S_ISREG(st.st_mode):
        return None
    if stat.S_ISDIR(st.st_mode):
        return "is a folder, not a file"
    kind = "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "a device"
    return f"not a regular file ({kind})"


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with named(path):
        tmp.write_bytes(data)
    tmp.replace(path)
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def ours(folder: Path) -> bool:
    """Whether `folder` is a results folder usmforce wrote (a real folder, not a link, holding MARKER)."""
    folder = Path(folder)
    return folder.is_dir() and not folder.is_symlink() and (folder / MARKER).is_file()


def check_replaceable(folder: Path) -> None:
    """Nothing, or nothing but a results folder usmforce wrote, at `folder`; else ResultsFolderError."""
    if (folder.exists() or folder.is_symlink()) and not ours(folder):
        what = "a link" if folder.is_symlink() else "a folder" if folder.is_dir() else "a file"
        raise ResultsFolderError(f"{folder}: {what} that usmforce did not write (no {MARKER} file in it) is in the "
                                 f"way; it is neither replaced nor removed: move it away, or give another --name or "
                                 f"--out")


def remove_folder(folder: Path) -> None:
    """Remove a results folder usmforce wrote (nothing if there is none); ResultsFolderError for anything else."""
    folder = Path(folder)
    check_replaceable(folder)
    shutil.rmtree(folder, ignore_errors=True)


def partial_folder(parent: Path, name: str) -> Path:
    """A new, marked, empty folder parent/.NAME.partial-<pid>-<random> for writing the results folder NAME (a
    run's name, or NAME.failed); the run's name is checked (usmforce.paths.check_name): the folder stays in
    `parent`."""
    check_name(name.removesuffix(".failed"), f"{parent}: results folder name")
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    (tmp / MARKER).write_text(_MARKER_TEXT)
    return tmp


def remove_stale_partials(parent: Path, name: str | None = None) -> None:
    """Remove the temporary folders (.NAME.partial-*, .NAME.old) a killed writer left in `parent` (of the
    results folder `name`, or of every one); call it holding the folder's lock (results_lock)."""
    stem = re.escape(name) if name is not None else r".+"
    pattern = re.compile(rf"\.{stem}\.(partial-\d+-[0-9a-f]+|old)")
    for p in Path(parent).glob(".*"):
        if pattern.fullmatch(p.name) and ours(p):
            shutil.rmtree(p, ignore_errors=True)


def replace_folder(tmp: Path, final: Path) -> None:
    """Rename the complete folder `tmp` to `final`, replacing a folder of that name that usmforce wrote
    (ResultsFolderError, nothing changed, for any other thing at `final`)."""
    check_replaceable(final)
    old = final.with_name(f".{final.name}.old")
    if final.exists():
        remove_folder(old)
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def write_folder(parent: Path, name: str, files: dict) -> Path:
    """parent/name/ holding `files` (file name -> bytes) and MARKER, written whole or not at all."""
    final = Path(parent) / name
    check_replaceable(final)
    tmp = partial_folder(parent, name)
    try:
        with named(final):
            for fname, data in files.items():
                (tmp / Path(fname).name).write_bytes(data)
        replace_folder(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


#: the locks this process holds: lock file -> [open file, count, exclusive]; a writer inside another (a suite's
#: runs) takes the lock it holds already
_HELD: dict = {}


def _flock(path: Path, exclusive: bool, what: str):
    """Take the flock of `path` (created if missing) without waiting; the open file, or None if another process
    holds it. An exclusive holder writes who it is into the file."""
    import fcntl
    fh = open(path, "a+")
    try:
        fcntl.flock(fh, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read(500).strip()
        fh.close()
        return None, holder
    if exclusive:
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {socket.gethostname()} ({what}, since {time.strftime('%Y-%m-%d %H:%M:%S')})\n")
        fh.flush()
    return fh, None


def _release(key: str) -> None:
    fh, count, exclusive = _HELD[key]
    if count > 1:
        _HELD[key][1] -= 1
        return
    del _HELD[key]
    if exclusive:
        fh.seek(0)
        fh.truncate()
    fh.close()   # closing the file releases the flock


@contextlib.contextmanager
def results_lock(folder: Path, name: str | None = None, what: str = "usmforce"):
    """The lock of a results folder, held while writing it: `folder` itself (name None: a batch's, a suite's
    folder; the lock file folder/.lock, exclusive), or the results folder folder/NAME of a run (folder/.NAME.lock
    exclusive, folder/.lock shared: runs of other names go on, a batch or suite on `folder` waits for none of
    them). Another process holding it: ResultsFolderError naming the holder (pid, host, command). flock
    locks end with their process, also a killed one. `folder` is created; a file in its place is refused."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        bad = next((p for p in [folder, *folder.parents] if p.exists() and not p.is_dir()), folder)
        raise ResultsFolderError(f"{bad}: is a file, not a folder; the results folder {folder} cannot be made "
                                 f"there: give --out a folder") from None
    if name is None and ours(folder):     # a run's folder: replaced whole by the next run of its name
        raise ResultsFolderError(f"{folder}: is the results folder of one run (it holds {MARKER}); a batch or suite "
                                 f"that wrote into it would be deleted with it by that run's next result: give "
                                 f"--out a folder of its own")
    try:
        import fcntl  # noqa: F401
    except ImportError:          # no flock on this platform: no lock
        yield
        return
    wanted = [(folder / ".lock", name is None)]
    if name is not None:
        check_name(name, f"{folder}: results folder name")
        wanted.append((folder / f".{name}.lock", True))
    whole = os.path.realpath(folder / ".lock")
    if whole in _HELD and _HELD[whole][2]:      # this process writes the whole folder already (a suite's runs)
        yield
        return
    taken = []
    try:
        for path, exclusive in wanted:
            key = os.path.realpath(path)
            if key in _HELD:
                _HELD[key][1] += 1
                taken.append(key)
                continue
            fh, holder = _flock(path, exclusive, what)
            if fh is None:
                target = folder / name if name is not None and path.name != ".lock" else folder
                raise ResultsFolderError(
                    f"{target}: another process is writing these results ({holder or 'a run into ' + str(folder)}); "
                    f"two writers would mix them: wait for it to finish, or give another --out"
                    + (" or --name" if name is not None else ""))
            _HELD[key] = [fh, 1, exclusive]
            taken.append(key)
        yield
    finally:
        for key in reversed(taken):
            _release(key)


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
