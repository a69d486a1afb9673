"""One FMI 2.0 or FMI 3.0 co-simulation FMU instance driven through FMPy, with a fast per-step path.

`read_description(path)` is the one way to open an FMU file and read its modelDescription.xml
(every other module uses it): an `FmuError` with a one-line reason for a missing file, a folder,
a file that is not a zip archive, an archive without modelDescription.xml, or invalid XML.

`FmuInstance` extracts the FMU safely (no entry may leave the temporary folder), instantiates it
with a logger that keeps the FMU's messages, sets start values by name, initialises, and gives
the per-step calls as `StepCalls` (`lean_calls`): fmi2SetReal, fmi2DoStep and fmi2GetReal as
function pointers without argtypes, each bound once to exact ctypes arguments (the component as
c_void_p, value-reference and value arrays, c_size_t counts, the step size and a shared clock as
c_double), so a call converts nothing (ctypes' argtypes checks cost more than a native FMU's whole
call). Every failure raises `FmuError` naming the FMU instance, the call, the time and the FMU's
own last messages. `free()` always
releases the instance and removes the temporary folder; use it as a context manager.

An FMI 3.0 FMU (fmiVersion="3.0", e.g. the native flavour's fmus/fmi3/) runs through FMPy's
FMU3Slave with the same calls in FMI 3.0's form: fmi3SetFloat64/fmi3SetInt32 for start values,
fmi3EnterInitializationMode with the start and stop time, fmi3GetFloat64, and fmi3DoStep bound
with its four output arguments; its Float64 and Int32 variables are the Real and Integer ones
here. The names of the calls in the messages are FMI 3.0's.

After a call returned fmi2Error, FMI 2.0 (section 2.1.3) allows only fmi2FreeInstance or fmi2Reset:
`free()` then skips fmi2Terminate. After fmi2Fatal it allows no further call on the instance,
not even fmi2FreeInstance: `free()` then only removes the folder and leaves the library loaded
(pythonfmu 0.7.0 has already torn its instance down when it answers fatal, and releases its
Python objects a second time if fmi2FreeInstance follows, which crashes the host later).
"""
from __future__ import annotations

import ctypes
import logging
import re
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from functools import partial

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
    fmi2CallbackFreeMemoryTYPE, fmi2Integer, fmi2Real, fmi2ValueReference
from fmpy.fmi1 import calloc, free as c_free
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3Int32, fmi3LogMessageCallback

from usmforce.errors import UsmforceError
from usmforce.files import named, not_regular

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
#: the variable types that are Real / Integer here: FMI 2.0's names and FMI 3.0's
REAL_TYPES = ("Real", "Float64")
INTEGER_TYPES = ("Integer", "Int32")
#: the per-step calls of each FMI version
_CALLS = {2: {"set_real": "fmi2SetReal", "do_step": "fmi2DoStep", "get_real": "fmi2GetReal",
              "set_integer": "fmi2SetInteger", "get_integer": "fmi2GetInteger", "instantiate": "fmi2Instantiate"},
          3: {"set_real": "fmi3SetFloat64", "do_step": "fmi3DoStep", "get_real": "fmi3GetFloat64",
              "set_integer": "fmi3SetInt32", "get_integer": "fmi3GetInt32",
              "instantiate": "fmi3InstantiateCoSimulation"}}


#: instances that answered fmi2Fatal, kept (with their callbacks) for the life of the process
_AFTER_FATAL: list = []


class FmuError(UsmforceError, RuntimeError):
    """An FMU could not be loaded, or one of its FMI calls failed."""


#: characters FMPy leaves unencoded in the resource URI (Path.as_uri), plus the space: pythonfmu
#: 0.7.0's fmi2Instantiate decodes nothing but %20, so any other %XX it gets (from '+', '%', '#',
#: non-ASCII, ...) stays in the path and its class lookup finds nothing (a NULL it does not check:
#: the host process crashes)
_URI_SAFE = re.compile(r"[A-Za-z0-9_.~/ -]*")


def folder_label(name: str) -> str:
    """A component name as it may appear in a folder name: other characters become '_'."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)[:40] or "_"


def check_unzip_folder(folder: Path, label: str) -> None:
    """Refuse an extraction folder whose path pythonfmu cannot read back from its file: URI."""
    text = str(Path(folder).resolve())
    if not _URI_SAFE.fullmatch(text):
        bad = sorted({c for c in text if not _URI_SAFE.fullmatch(c)})
        raise FmuError(f"{label}: the temporary folder {text!r} contains {', '.join(map(repr, bad))}, which a "
                       "pythonfmu FMU cannot read back from its resource URI (it decodes only %20); set TMPDIR to "
                       "a folder whose path has only letters, digits, spaces and _ . ~ / -")


def safe_extract(archive: Path, dest: Path, skip: tuple = ()) -> Path:
    """Extract a zip archive (FMU or SSP) into `dest`, refusing entries that would leave it;
    entries under the folders in `skip` (e.g. an FMU's "sources/") are not extracted."""
    archive = Path(archive)
    why = not_regular(archive)
    if why is not None:
        raise FmuError(f"{archive}: {why}")
    if not zipfile.is_zipfile(archive):
        raise FmuError(f"{archive}: not a zip archive (an FMU/SSP must be a zip file)")
    with zipfile.ZipFile(archive) as zf:
        return extract_zip(zf, dest, str(archive), skip)


#: the largest entry and the largest total an archive (FMU, SSP, a batch's bundle) may extract to: the project's
#: own FMUs hold about 5 MB; these bounds refuse an entry that would fill the temporary folder's disk
MAX_ENTRY_BYTES = 256 << 20
MAX_ARCHIVE_BYTES = 1 << 30


def extract_zip(zf: zipfile.ZipFile, dest: Path, label: str, skip: tuple = ()) -> Path:
    """Extract an open zip into `dest` after checking that no entry would be written outside it and that no entry
    is larger than MAX_ENTRY_BYTES nor all of them larger than MAX_ARCHIVE_BYTES (their declared sizes: zipfile
    reads an entry no further than its declared size and checks its CRC). A write the machine refuses (disk
    full) is an OSError naming `dest`."""
    dest = Path(dest).resolve()
    infos = [i for i in zf.infolist() if not (skip and i.filename.startswith(skip))]
    for name in zf.namelist():
        p = PurePosixPath(name.replace("\\", "/"))
        if p.is_absolute() or ".." in p.parts or ":" in name:
            raise FmuError(f"{label}: entry {name!r} would be written outside the extraction folder; refused")
    for info in infos:
        if info.file_size > MAX_ENTRY_BYTES:
            raise FmuError(f"{label}: entry {info.filename!r} would extract to {info.file_size} bytes, more than "
                           f"{MAX_ENTRY_BYTES} (usmforce.fmi.fmu.MAX_ENTRY_BYTES); refused")
    total = sum(i.file_size for i in infos)
    if total > MAX_ARCHIVE_BYTES:
        raise FmuError(f"{label}: would extract to {total} bytes, more than {MAX_ARCHIVE_BYTES} "
                       f"(usmforce.fmi.fmu.MAX_ARCHIVE_BYTES); refused")
    with named(dest):
        zf.extractall(dest, infos)
    return dest


_DESCRIPTIONS: dict = {}   # (path, size, mtime) -> ModelDescription: a worker runs the same FMUs many times

#: Where a batch's worker keeps its FMUs extracted across its runs (None, the default: every instance extracts
#: into a folder of its own and removes it when freed). usmforce.batch.bundle sets it to a folder inside the
#: worker's bundle folder, which is removed with it when the worker ends.
KEEP_EXTRACTED: Path | None = None
_EXTRACTED: dict = {}      # (path, size, mtime) -> the folder it is extracted into (KEEP_EXTRACTED)
_POOL: dict = {}           # KEEP_EXTRACTED's instances between runs: (FMU version, name, ports, units) -> FmuInstance


def _pool_key(path: Path, name: str, ports: dict | None, scales: dict | None):
    st = Path(path).stat()
    return (str(Path(path).resolve()), st.st_size, st.st_mtime_ns, name, tuple(sorted((ports or {}).items())),
            tuple(sorted((scales or {}).items())))


def kept(path: Path, name: str, ports: dict | None = None, scales: dict | None = None) -> "FmuInstance | None":
    """In a batch's worker (KEEP_EXTRACTED set), the instance an earlier run of the same FMU file version, name,
    ports and units left (release), reset to its state after instantiation; else None (make an FmuInstance)."""
    if KEEP_EXTRACTED is None:
        return None
    try:
        return _POOL.pop(_pool_key(path, name, ports, scales), None)
    except OSError:
        return None


def release(inst: "FmuInstance", healthy: bool) -> None:
    """The end of an instance's run: in a batch's worker, a healthy instance (its run completed, no call failed) of
    one of the project's native FMUs is reset (fmi2Reset / fmi3Reset: every value back to its start value, the
    state as instantiated) and kept for the worker's next run of that FMU; every other instance is freed. (The
    project's native reset is tested to give the next run a fresh instance's rows; a foreign FMU's is not
    trusted, and a pythonfmu FMU's keeps the Python slave's state.)"""
    if (KEEP_EXTRACTED is not None and healthy and inst._fmu is not None and not (inst.fatal or inst.error)
            and (inst.md.generationTool or "").startswith("usmforce")):
        try:
            key = _pool_key(inst.path, inst.name, inst.ports, inst.scales)
            status = getattr(inst._fmu, f"fmi{inst.fmi}Reset")(inst._fmu.component)
        except Exception:
            status = None
        if status == 0 and key not in _POOL:
            inst.messages.clear()
            _POOL[key] = inst
            return
    inst.free()


def read_description(path):
    """fmpy's ModelDescription of the FMU file `path` (read once per file version; treat it as
    read-only), or FmuError with a one-line reason."""
    path = Path(path)
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    except OSError:
        key = None
    if key in _DESCRIPTIONS:
        return _DESCRIPTIONS[key]
    md = _read_description(path)
    if key is not None:
        if len(_DESCRIPTIONS) > 64:
            _DESCRIPTIONS.clear()
        _DESCRIPTIONS[key] = md
    return md


def _read_description(path: Path):
    why = not_regular(path)
    if why is not None:
        raise FmuError(f"{path}: is a directory; give the .fmu file" if why.startswith("is a folder") else f"{path}: {why}")
    if not zipfile.is_zipfile(path):
        raise FmuError(f"{path}: not a zip archive (an FMU must be a zip file)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise FmuError(f"{path}: unreadable zip archive: {exc}") from None
    if "modelDescription.xml" not in names:
        raise FmuError(f"{path}: no modelDescription.xml at the top of the archive; not an FMU")
    try:
        return read_model_description(str(path))
    except Exception as exc:  # lxml syntax errors, fmpy's schema/validation messages
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise FmuError(f"{path}: invalid modelDescription.xml: {text}") from None


_FMU_LOG = logging.getLogger("usmforce.fmi.fmu")

#: an FMI function returning fmi2Status, called without argtypes: ctypes passes ctypes instances
#: as they are (arrays by address) and converts nothing, so every argument must have its exact C type
_BARE = ctypes.CFUNCTYPE(ctypes.c_int)
_TRUE = ctypes.c_int(1)   # fmi2Boolean fmi2True (noSetFMUStatePriorToCurrentPoint)


class StepCalls:
    """fmi2SetReal (inputs), fmi2DoStep and fmi2GetReal (outputs) of one instance, each a partial
    of a bare function pointer with its exact ctypes arguments bound once: calling one returns the
    fmi2Status as an int and converts nothing. The caller checks every status (FmuInstance.step_failed
    names the FMU, the call and the time). Valid until the instance is freed.

    inp / out: the fmi2Real arrays the calls read and write, in the order of `inputs` / `outputs`;
    inp_view / out_view: memoryviews of the same memory (format 'd'), faster to index from Python;
    set_inputs / get_outputs: None when there are no inputs / outputs.
    """
    __slots__ = ("inputs", "outputs", "inp", "out", "inp_view", "out_view", "set_inputs", "do_step",
                 "get_outputs", "_flags", "_raw")

    def __init__(self, inst: "FmuInstance", inputs: list, outputs: list, clock, step: float):
        names = _CALLS[inst.fmi]
        component = ctypes.c_void_p(inst._fmu.component)
        set_real, do_step, get_real = (_BARE(ctypes.cast(inst._function(names[n]), ctypes.c_void_p).value)
                                       for n in ("set_real", "do_step", "get_real"))
        self.inputs, self.outputs = inputs, outputs
        self.inp, self.out = (fmi2Real * len(inputs))(), (fmi2Real * len(outputs))()
        self.inp_view = memoryview(self.inp).cast("B").cast("d")
        self.out_view = memoryview(self.out).cast("B").cast("d")
        # FMI 3.0's get/set take the number of values after the values (= the count: scalars only)
        tail = lambda n: (ctypes.c_size_t(n),) if inst.fmi == 3 else ()   # noqa: E731
        self.set_inputs = partial(set_real, component, inst.real_refs(inputs), ctypes.c_size_t(len(inputs)),
                                  self.inp, *tail(len(inputs))) if inputs else None
        self.get_outputs = partial(get_real, component, inst.real_refs(outputs), ctypes.c_size_t(len(outputs)),
                                   self.out, *tail(len(outputs))) if outputs else None
        self._raw = ()
        if any(n in inst.scales for n in inputs + outputs):
            self._convert(inst.scales)
        if inst.fmi == 3:
            # eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime: written by the FMU
            self._flags = (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64())
            self.do_step = partial(do_step, component, clock, fmi3Float64(step), fmi3Boolean(True),
                                   *(ctypes.byref(x) for x in self._flags))
        else:
            self._flags = ()
            self.do_step = partial(do_step, component, clock, fmi2Real(step), _TRUE)


    def _convert(self, scales: dict) -> None:
        """An FMU in other units than the interface's SI ones (FmuInstance `scales`: name -> SI value of one
        of the FMU's units, e.g. 0.001 for mm): the calls then read and write `inp`/`out` in SI, the FMU
        gets and gives its own units through arrays of its own (value / factor in, value * factor out).
        Python functions, not bound C calls: such a unit runs on the master's Python loop."""
        n_in, n_out = len(self.inputs), len(self.outputs)
        raw_in, raw_out = (fmi2Real * max(1, n_in))(), (fmi2Real * max(1, n_out))()
        self._raw = (raw_in, raw_out)
        inp, out = self.inp_view, self.out_view
        to_fmu = tuple((i, scales.get(n, 1.0)) for i, n in enumerate(self.inputs))
        to_si = tuple((j, scales.get(n, 1.0)) for j, n in enumerate(self.outputs))
        if self.set_inputs is not None:
            bound = self.set_inputs
            raw_set = partial(bound.func, *bound.args[:3], raw_in, *bound.args[4:])

            def set_inputs():
                for i, factor in to_fmu:
                    raw_in[i] = inp[i] / factor
                return raw_set()
            self.set_inputs = set_inputs
        if self.get_outputs is not None:
            bound = self.get_outputs
            raw_get = partial(bound.func, *bound.args[:3], raw_out, *bound.args[4:])

            def get_outputs():
                status = raw_get()
                for j, factor in to_si:
                    out[j] = raw_out[j] * factor
                return status
            self.get_outputs = get_outputs


def archive_platforms(path: Path) -> list:
    """The platform folders an FMU archive has binaries for (binaries/<platform>/...), sorted."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    return sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})


def binary_path(md) -> str:
    """The archive path of a co-simulation FMU's binary for this platform, where FMPy loads it from: FMI 2.0's
    binaries/linux64/, FMI 3.0's binaries/x86_64-linux/ (md: its fmpy model description)."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    folder = platform_tuple if md.fmiVersion.startswith("3.") else platform
    return f"binaries/{folder}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"


class FmuInstance:
    def __init__(self, path: Path, name: str, logging_on: bool = True, ports: dict | None = None,
                 scales: dict | None = None):
        """ports: interface name -> the FMU's own (its variables are then also found under the interface's
        names); scales: interface name -> the SI value of one of the FMU's units of it (0.001: the FMU
        takes or gives mm where the interface has m; the lean calls convert, see StepCalls)."""
        self.path = Path(path)
        self.name = name
        self.scales = {n: float(f) for n, f in (scales or {}).items() if f != 1.0}
        self.ports = dict(ports or {})
        self.messages: list[tuple[str, str]] = []
        self.fatal = False  # a call returned fmi2Fatal: no further FMI call is allowed
        self.error = False  # a call returned fmi2Error: only fmi2FreeInstance (or fmi2Reset) is allowed
        # the instance name is only a label here: '+', '%', spaces ... must not reach the folder name
        self._tmp = None   # the extraction folder this instance owns (removed when it is freed)
        self._fmu = None
        try:
            self.md = read_description(self.path)
            unzipped = self._unzip(name)
            if self.md.coSimulation is None:
                raise FmuError(f"{self.path}: not a co-simulation FMU")
            self.variables = {v.name: v for v in self.md.modelVariables}
            for role, own in (ports or {}).items():   # a controller from elsewhere: its own names under the roles'
                self.variables[role] = self.var(own)
            self.fmi = 3 if self.md.fmiVersion.startswith("3.") else 2
            self.calls = _CALLS[self.fmi]
            binary = Path(binary_path(self.md))
            if not (unzipped / binary).is_file():
                raise FmuError(f"{self.path}: has no binary for this platform ({binary.as_posix()} missing; "
                               f"binaries for: {', '.join(archive_platforms(self.path)) or 'none'})")
            slave = FMU3Slave if self.fmi == 3 else FMU2Slave
            try:
                self._fmu = slave(guid=self.md.guid, unzipDirectory=str(unzipped),
                                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
            except Exception as exc:
                raise FmuError(f"{self.path}: cannot load its binary for this platform: {exc}") from None
            try:
                if self.fmi == 3:   # FMI 3.0's logger has no instance name
                    self._callbacks = None
                    self._fmu.instantiate(loggingOn=logging_on,
                                          logMessage=lambda env, status, category, message:
                                          self._log(env, None, status, category, message))
                else:
                    self._callbacks = fmi2CallbackFunctions()
                    self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
                    self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                    self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(c_free)
                    self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
            except Exception:
                self._fmu.freeLibrary()
                self._fmu = None
                raise FmuError(self._explain(self.calls["instantiate"], None)) from None
            self._instantiated = True
            self._c = self._fmu.component
            self._do_step = self._function(self.calls["do_step"])
            self._set_real = self._function(self.calls["set_real"])
            self._get_real = self._function(self.calls["get_real"])
        except BaseException:
            self.free()
            raise

    def _not_run(self) -> tuple:
        """The archive folders this instance does not run, left out of its extraction: a native FMU's C sources and
        the binaries of other platforms."""
        if self.md.coSimulation is None:
            return ("sources/",)
        here = binary_path(self.md).rsplit("/", 1)[0] + "/"
        return ("sources/",) + tuple(f"binaries/{b}/" for b in archive_platforms(self.path) if f"binaries/{b}/" != here)

    def _unzip(self, name: str) -> Path:
        """The FMU extracted (its C sources left out): into a folder of this instance's own, or, in a batch's worker
        (KEEP_EXTRACTED set), once per FMU file version into that folder, shared by the worker's later runs."""
        version = None
        if KEEP_EXTRACTED is not None and KEEP_EXTRACTED.is_dir():
            st = self.path.stat()
            version = (str(self.path.resolve()), st.st_size, st.st_mtime_ns)
            if version in _EXTRACTED and _EXTRACTED[version].is_dir():
                return _EXTRACTED[version]
        folder = Path(tempfile.mkdtemp(prefix=f"usmforce_{folder_label(name)}_",
                                       dir=KEEP_EXTRACTED if version is not None else None))
        if version is None:
            self._tmp = folder
        safe_extract(self.path, folder, skip=self._not_run())
        if (self.md.generationTool or "").startswith("PythonFMU"):
            check_unzip_folder(folder, f"FMU {name!r} ({self.path.name})")
        if version is not None:
            _EXTRACTED[version] = folder
        return folder

    def _function(self, name: str):
        """The FMU's ctypes function `name` as FMPy set it up (its argtypes and restype): the attribute of
        FMPy's public library handle `dll` (a ctypes CDLL keeps the function object it first returned, the
        one FMPy configured when it loaded the library)."""
        f = getattr(self._fmu.dll, name)
        if f.argtypes is None:   # not one FMPy set up: ctypes would pass doubles as ints
            raise FmuError(f"{self.path}: FMPy has not set up {name} (no argument types)")
        return f

    def _values(self, name: str, vr, n: int, buf):
        """fmi2Get/Set<type>(c, vr, n, buf) or FMI 3.0's (c, vr, n, buf, n): the status."""
        args = (self._c, vr, n, buf) + ((n,) if self.fmi == 3 else ())
        return self._function(name)(*args)

    # -- logging and errors ---------------------------------------------------------------------
    def _log(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append((_STATUS[status] if 0 <= status < 6 else str(status), text))
        if _FMU_LOG.isEnabledFor(10):  # `usmforce -v`: the FMUs' own messages (logging.DEBUG)
            _FMU_LOG.debug("%s (%s) [%s]: %s", self.name, self.path.name, self.messages[-1][0], text)

    def _explain(self, call: str, t: float | None) -> str:
        when = "" if t is None else f" at t = {t:.6g} s"
        # pythonfmu adds its own "Fatal py exception encountered: [call] ..." after the FMU's reason
        bad = [" ".join(m.split()) for s, m in self.messages if s in ("error", "fatal", "warning")]
        # ... which is the only reason given by a pythonfmu FMU that raised without logging one
        last = ([m for m in bad if "Fatal py exception encountered" not in m] or bad)[-3:]
        why = ("; FMU says: " + " | ".join(last)) if last else ""
        return f"FMU {self.name!r} ({self.path.name}): {call} failed{when}{why}"

    def _check(self, status: int, call: str, t: float | None = None) -> None:
        if status > 1:
            self.fatal |= status == 4
            self.error |= status == 3
            raise FmuError(self._explain(f"{call} (status {_STATUS[status] if status < 6 else status})", t))

    # -- set-up -----------------------------------------------------------------------------------
    def var(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"FMU {self.name!r} ({self.path.name}) has no variable {name!r}") from None

    def set(self, values: dict) -> None:
        """Set start values by name (Real or Integer), before `initialize`."""
        for name, value in values.items():
            v = self.var(name)
            vr = (fmi2ValueReference * 1)(v.valueReference)
            try:
                if v.type in INTEGER_TYPES:
                    if float(value) != int(value):
                        raise FmuError(f"FMU {self.name!r}: {name} is an Integer; got {value!r}")
                    status = self._values(self.calls["set_integer"], vr, 1, (fmi2Integer * 1)(int(value)))
                elif v.type in REAL_TYPES:
                    status = self._values(self.calls["set_real"], vr, 1, (fmi2Real * 1)(float(value)))
                else:
                    raise FmuError(f"FMU {self.name!r}: {name} has type {v.type}; only Real and Integer can be set")
            except FmuError:
                raise
            except Exception as exc:
                status = getattr(exc, "status", None)
            if status is None or status > 1:   # the documented message names the value, not the status
                self.fatal |= status == 4
                self.error |= status == 3
                raise FmuError(self._explain(f"setting {name} = {value!r}", None)) from None

    def initialize(self, t0: float = 0.0, stop_time: float | None = None) -> None:
        if self.fmi == 3:   # no setupExperiment: the times go to fmi3EnterInitializationMode
            for call, args in (("fmi3EnterInitializationMode", dict(startTime=t0, stopTime=stop_time)),
                               ("fmi3ExitInitializationMode", {})):
                try:
                    {"fmi3EnterInitializationMode": self._fmu.enterInitializationMode,
                     "fmi3ExitInitializationMode": self._fmu.exitInitializationMode}[call](**args)
                except Exception as exc:
                    self.fatal |= getattr(exc, "status", None) == 4
                    self.error |= getattr(exc, "status", None) == 3
                    raise FmuError(self._explain(call, t0)) from None
            return
        for call, args in (("fmi2SetupExperiment", dict(startTime=t0, stopTime=stop_time)),
                           ("fmi2EnterInitializationMode", {}), ("fmi2ExitInitializationMode", {})):
            try:
                {"fmi2SetupExperiment": self._fmu.setupExperiment,
                 "fmi2EnterInitializationMode": self._fmu.enterInitializationMode,
                 "fmi2ExitInitializationMode": self._fmu.exitInitializationMode}[call](**args)
            except Exception as exc:
                self.fatal |= getattr(exc, "status", None) == 4
                self.error |= getattr(exc, "status", None) == 3
                raise FmuError(self._explain(call, t0)) from None

    def get(self, names) -> list:
        """Read Real or Integer variables by name (slow path, for set-up and checks)."""
        out = []
        for n in names:
            v = self.var(n)
            vr = (fmi2ValueReference * 1)(v.valueReference)
            kind = "get_integer" if v.type in INTEGER_TYPES else "get_real"
            buf = ((fmi2Integer if kind == "get_integer" else fmi2Real) * 1)()
            self._check(self._values(self.calls[kind], vr, 1, buf), f"{self.calls[kind]}({n})")
            out.append(buf[0])
        return out

    def set_inputs(self, names, values) -> None:
        """Write Real inputs by name (slow path; the master uses `step_functions`)."""
        vrs = self.real_refs(names)
        buf = (fmi2Real * len(names))(*values)
        self._check(self._values(self.calls["set_real"], vrs, len(names), buf), self.calls["set_real"])

    def do_step(self, t: float, h: float) -> None:
        if self.fmi == 3:
            event, terminate, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
            status = self._do_step(self._c, t, h, True, ctypes.byref(event), ctypes.byref(terminate),
                                   ctypes.byref(early), ctypes.byref(last))
        else:
            status = self._do_step(self._c, t, h, 1)
        if status > 1:
            raise self.step_failed(status, t)

    # -- fast path ----------------------------------------------------------------------------------
    def real_refs(self, names):
        for n in names:
            if self.var(n).type not in REAL_TYPES:
                raise FmuError(f"FMU {self.name!r}: {n} is not a Real variable")
        return (fmi2ValueReference * len(names))(*[self.var(n).valueReference for n in names])

    def step_functions(self):
        """(component, fmi2DoStep, fmi2SetReal, fmi2GetReal): raw ctypes functions (FMI 2.0 only: the
        benchmark's routes call them with FMI 2.0's arguments)."""
        if self.fmi != 2:
            raise FmuError(f"FMU {self.name!r} ({self.path.name}): step_functions are FMI 2.0's; this FMU is FMI 3.0")
        return self._c, self._do_step, self._set_real, self._get_real

    def lean_calls(self, inputs, outputs, clock: ctypes.c_double, step: float) -> "StepCalls":
        """The per-step calls with every argument bound (see StepCalls); `clock` holds the
        communication point each fmi2DoStep starts from (set clock.value before the call)."""
        if type(clock) is not fmi2Real:
            raise TypeError(f"clock must be a {fmi2Real.__name__} (the exact type fmi2DoStep takes)")
        return StepCalls(self, list(inputs), list(outputs), clock, step)

    def step_failed(self, status: int, t: float, call: str | None = None) -> FmuError:
        call = call or self.calls["do_step"]
        self.fatal |= status == 4
        self.error |= status == 3
        return FmuError(self._explain(f"{call} (status {_STATUS[status] if 0 <= status < 6 else status})", t))

    # -- tear-down --------------------------------------------------------------------------------
    def free(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is not None and self.fatal:
            _AFTER_FATAL.append((fmu, self._callbacks))  # no FMI call after fmi2Fatal; stays loaded (see above)
        elif fmu is not None:
            version = self.fmi
            if not self.error:  # after an error: straight to FreeInstance (FMI 2.0 2.1.3)
                try:
                    getattr(fmu, f"fmi{version}Terminate")(fmu.component)
                except Exception:
                    pass
            try:
                getattr(fmu, f"fmi{version}FreeInstance")(fmu.component)
            finally:
                fmu.freeLibrary()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()

    def __del__(self):
        try:
            self.free()
        except Exception:
            pass

