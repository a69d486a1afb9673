"""One base for every error the project reports to its user, and the exit codes they map to.

Every error a user can cause or meet (a bad file, name or value; a run that failed; a cluster
that cannot be reached) is a `UsmforceError`; its message names the problem and where it is
(file, key, variable), and its `exit_code` is what the command line returns (docs/errors.md).
The command line catches this one class; anything else that escapes is a bug (exit 4).

The models' own `ParameterError` (usmforce.runtime.interface) lives below the host side and
cannot derive from this class; the host re-raises it as `ParameterValueError` where it calls a
model core (usmforce.cosim.cores).
"""
from __future__ import annotations

import difflib

import errno

EXIT_OK = 0
EXIT_VERDICT = 1      # validate / check-controller: the check found a problem
EXIT_USAGE = 2        # bad command line or bad input (refused before anything was simulated)
EXIT_FAILED = 3       # a run failed while simulating, or some runs of a suite/batch failed
EXIT_INTERNAL = 4     # an unexpected exception: a bug
EXIT_INTERRUPTED = 130


# OSError numbers that are the machine's answer, not a bug: disk full, quota, no permission, read-only file
# system, an I/O error of the device, too many open files. The command line reports them as a failed command
# (exit 3) naming the path; any other OSError escaping is a bug (exit 4).
ENVIRONMENT_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EACCES", "EPERM", "EROFS", "EIO",
                                                           "EMFILE", "ENFILE", "EISDIR", "ENOTDIR")
                               if hasattr(errno, n))
#: a folder where a file goes, or a file where a folder goes: another path, not more space, helps
_PATH_ERRNOS = frozenset((errno.EISDIR, errno.ENOTDIR))


def environment_error(exc: BaseException) -> str | None:
    """The one-line message of an OSError the machine caused (ENVIRONMENT_ERRNOS), naming the path, or None."""
    if not isinstance(exc, OSError) or exc.errno not in ENVIRONMENT_ERRNOS:
        return None
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None) or "(no path given)"
    advice = "give another path" if exc.errno in _PATH_ERRNOS else "free space or fix the permission"
    return (f"{where}: {exc.strerror or errno.errorcode.get(exc.errno, exc.errno)} "
            f"[{errno.errorcode.get(exc.errno, exc.errno)}]; results finished before are kept: {advice} and run the "
            f"same command again")


class UsmforceError(Exception):
    """Base of the errors reported to the user; `exit_code` is the command line's exit status."""

    exit_code = EXIT_USAGE


class ScenarioError(UsmforceError, ValueError):
    """A scenario, suite or sweep is wrong (a key, a value, a parameter name); the message names the
    file and the key. Defined here, below the host's layers, so that the code that checks a key
    against an FMU (usmforce.cosim.system) raises it too; re-exported by usmforce.experiments.scenario."""


def error_record(exc: BaseException, traceback_text: str | None = None) -> dict:
    """An error as it crosses a process (a worker's run to the client): its message, its kind (the class a user
    meets: a failed run's own kind, docs/errors.md), the exit code the command line gives it, and the traceback
    of anything that is not a UsmforceError (a bug, exit EXIT_INTERNAL)."""
    kind = getattr(exc, "kind", None) or type(exc)
    known = isinstance(exc, UsmforceError)
    out = {"error": str(exc) if known else f"{type(exc).__name__}: {exc}", "kind": kind.__name__,
           "exit_code": exc.exit_code if known else EXIT_INTERNAL}
    if not known and traceback_text:
        out["traceback"] = traceback_text
    return out


def _folded(name: str) -> str:
    """A name with the slips a keyboard or a font makes alike: case, l for 1, o for 0, - for _."""
    return name.lower().replace("l", "1").replace("o", "0").replace("-", "_")


def near_names(name: str, known, n: int = 3) -> list:
    """Up to n of `known` that `name` was probably meant to be: those equal to it but for a slip (_folded:
    k_l -> k_1) first, then difflib's closest (cutoff 0.6)."""
    known = sorted(known)
    slips = [k for k in known if k != name and _folded(k) == _folded(name)]
    rest = [k for k in difflib.get_close_matches(name, known, n=n, cutoff=0.6) if k not in slips]
    return (slips + rest)[:n]


def close_matches(name: str, known) -> str:
    """"; did you mean 'k_1'? known: a, b, ..." for an unknown name among `known` (near_names)."""
    known = sorted(known)
    near = near_names(name, known)
    return (f"; did you mean {' or '.join(map(repr, near))}?" if near else ";") + f" known: {', '.join(known)}"


def unknown_names(names, known) -> str:
    """Every unknown name of `names`, each with its likely meaning: "'controler' (did you mean 'controller'?),
    'stop_tme' (did you mean 'stop_time'?)"."""
    out = []
    for name in names:
        near = near_names(str(name), known)
        out.append(shown(name) + (f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""))
    return ", ".join(out)


def unknown_keys(names, allowed) -> str:
    """"unknown keys 'controler' (did you mean 'controller'?), 'x'; allowed keys: a, b" for the keys `names` of
    a file that are not among `allowed`: every one at once, each with its likely meaning (unknown_names)."""
    names = sorted(map(str, names))
    return (f"unknown key{'s' * (len(names) > 1)} {unknown_names(names, allowed)}; "
            f"allowed keys: {', '.join(sorted(map(str, allowed)))}")


class UsageError(UsmforceError, ValueError):
    """A wrong command-line value found after argparse (e.g. a malformed --set)."""


class SettingError(UsmforceError, ValueError):
    """A simulation setting the master or an engine refuses (step size, stop time, order, a delay, the loop,
    the metrics window), e.g. given through the Python API; a scenario file's values are refused before
    that, with ScenarioError naming the file and the key."""


class ParameterValueError(UsmforceError, ValueError):
    """A parameter value a model core refuses (its ParameterError, raised on the host side)."""


class MissingDataError(UsmforceError, FileNotFoundError):
    """A file or folder the command needs is not there (results not computed yet, a broken install)."""


class ResultsFolderError(UsmforceError, RuntimeError):
    """A results folder cannot be written: another process is writing it (its lock, usmforce.files.results_lock),
    a file stands where the folder goes, or a folder usmforce did not write has the results' name (it is never
    replaced). Refused before anything is simulated (exit 2)."""


def shown(value, limit: int = 120) -> str:
    """repr(value) for a message, shortened to about `limit` characters (a 1 MB list is not echoed whole)."""
    import reprlib
    r = reprlib.Repr()
    r.maxstring = r.maxother = limit
    r.maxlist = r.maxtuple = r.maxdict = r.maxset = 8
    r.maxlevel = 3
    text = r.repr(value)
    return text if len(text) <= 2 * limit else text[:limit] + f"... ({len(text)} characters)"
