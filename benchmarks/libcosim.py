"""Run the project's SSP in libcosim (Open Simulation Platform, through libcosimpy).

`simulate_libcosim(ssp, variant=..., controller_fmu=..., stop=..., step=..., overrides=...)` loads
the SSD into libcosim's own SSP loader (`cosim_ssp_fixed_step_execution_create`), runs libcosim's
fixed-step algorithm and returns a `usmforce.master.Result` with the same columns as the project's
master (`time`, then `<component>.<output>` for every connector output, in SSD order).

What is libcosim's and what is ours:
- libcosim parses the SSD, instantiates the FMUs (its own FMI Library import, its own unpacking),
  applies the SSD's parameter bindings, wires the connections, initialises and steps. Its
  algorithm is Jacobi: every FMU steps on the values exchanged at the last communication point;
  compare with `usmforce.master.simulate(..., mode="jacobi")`.
- Which SSD: the archive `.ssp` itself when no variant is asked for (libcosim opens
  `SystemStructure.ssd` inside it); otherwise the variant's `.ssd` file (libcosim loads any
  `.ssd` file given by path; from an `.ssp` archive only `SystemStructure.ssd`, so the archive is
  extracted first). A `controller_fmu` is swapped in by changing the controller component's
  `source` in a temporary copy of the SSD (an absolute `file:` URI; the other files are reached
  through symbolic links to the SSP folder's entries, so their relative paths still resolve).
  libcosim always gets its step from the SSD's osp:FixedStepAlgorithm annotation, with
  numWorkerThreads="0" (libcosimpy's step_size argument would mean worker threads, in which an FMU
  failing during initialisation aborts the process); a different step also means such a copy.
- Parameters (`apply_parameters=True`, the default): every value the project's own reader finds
  (all parameter bindings of a component in document order, then `overrides`; checked against
  the FMU's modelDescription by `usmforce.system.component_specs`) is also set as a libcosim
  initial value, so libcosim and the project's master start from the same values. Needed because
  libcosim 0.11 applies only the *first* ParameterBinding of each component (it treats further
  bindings as alternative named sets); with `apply_parameters=False` only libcosim's loader
  acts (and `overrides`, always set as initial values).
- Recording: a libcosim buffered time-series observer on every recorded output; row k is the
  observer's sample at step k (time k step after the start, integer nanoseconds in libcosim).

Times in libcosim are integer nanoseconds: the step must be a whole number of nanoseconds. The
time libcosim passes to fmi2DoStep is (k step_ns) / 1e9 in double precision, the correctly rounded
t_k; the project's master passes t0 + k h. The two differ in the last bit for some k (e.g. k = 9
at h = 1 ms) - see docs/other-tools.md for what this does to the comparison.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from lxml import etree

from usmforce.fmi.fmu import FmuError
from usmforce.cosim.master import JACOBI, Result, SimulationError, step_count
from usmforce.ssp.read import SspFolder
from usmforce.errors import SettingError, UsmforceError
from usmforce.ssp import NS, SspError
from usmforce.cosim.system import component_specs

NS_PER_S = 1_000_000_000
_REAL, _INTEGER = 0, 1          # libcosim variable types (CosimVariableType)
_CAUSALITY_OUTPUT = 2


class LibcosimError(UsmforceError, RuntimeError):
    """libcosim (or libcosimpy) is missing or refused the system; the message says why."""


def _libcosimpy():
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy import CosimLogging
        from libcosimpy._internal import get_last_error_message, libcosimc
    except ImportError as exc:
        raise LibcosimError(f"libcosimpy is not installed ({exc}); pip install libcosimpy==0.0.6") from None
    return CosimExecution, CosimObserver, CosimLogging, get_last_error_message, libcosimc


def libcosim_version() -> str:
    *_, libcosimc = _libcosimpy()

    class _Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    fn = libcosimc().cosim_libcosim_version
    fn.restype, fn.argtypes = _Version, []
    v = fn()
    return f"{v.major}.{v.minor}.{v.patch}"


def _step_ns(step: float) -> int:
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise SettingError(f"step = {step!r} s must be a positive finite number")
    ns = round(step * NS_PER_S)
    if ns < 1 or abs(ns - step * NS_PER_S) > 1e-6:
        raise SettingError(f"step = {step!r} s is not a whole number of nanoseconds (libcosim's time unit)")
    return ns


_ALGO = ("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
         "/osp:Algorithm/osp:FixedStepAlgorithm")


def annotated_algorithm(ssd: Path) -> tuple:
    """(base step [s], numWorkerThreads) of the SSD's libcosim FixedStepAlgorithm; (None, None) if none."""
    algo = etree.parse(str(ssd)).getroot().find(_ALGO, NS)
    if algo is None:
        return None, None
    threads = algo.get("numWorkerThreads")
    return float(algo.get("baseStepSize")), None if threads is None else int(threads)


def _base_step_attribute(step_ns: int) -> str:
    """baseStepSize text that libcosim turns into exactly step_ns (it truncates seconds * 1e9)."""
    x = step_ns / NS_PER_S
    while int(x * NS_PER_S) < step_ns:
        x = math.nextafter(x, math.inf)
    return repr(x)


def _ssd_copy(ssd: Path, root: Path, tmp: Path, step_ns: int, controller_fmu=None, keep_bindings=True) -> Path:
    """A copy of `ssd` in `tmp`: libcosim annotation with this step and no worker threads; the
    controller component's source replaced by `controller_fmu` (an absolute file URI) if given."""
    tree = etree.parse(str(ssd))
    top = tree.getroot()
    if controller_fmu is not None:
        comps = [c for c in top.iterfind(".//ssd:Component", NS) if c.get("name") == "controller"]
        if len(comps) != 1:
            raise SspError(f"{ssd}: expected one component named 'controller', found {len(comps)}")
        comps[0].set("source", Path(controller_fmu).resolve().as_uri())
        if not keep_bindings:
            for b in comps[0].findall("ssd:ParameterBindings", NS):
                comps[0].remove(b)
    algo = top.find(_ALGO, NS)
    if algo is None:
        de = top.find("ssd:DefaultExperiment", NS)
        if de is None:
            de = etree.Element(f"{{{NS['ssd']}}}DefaultExperiment")
            after = top.find("ssd:Annotations", NS)
            (after.addprevious if after is not None else top.append)(de)
        anns = de.find("ssd:Annotations", NS)
        if anns is None:
            anns = etree.SubElement(de, f"{{{NS['ssd']}}}Annotations")
        ann = etree.SubElement(anns, f"{{{NS['ssc']}}}Annotation", type="com.opensimulationplatform",
                               nsmap={"osp": NS["osp"]})
        algo = etree.SubElement(etree.SubElement(ann, f"{{{NS['osp']}}}Algorithm"),
                                f"{{{NS['osp']}}}FixedStepAlgorithm")
    algo.set("baseStepSize", _base_step_attribute(step_ns))
    algo.set("numWorkerThreads", "0")
    for entry in root.iterdir():          # relative paths in the SSD resolve against the copy's folder
        if entry.suffix != ".ssd":
            try:
                os.symlink(entry.resolve(), tmp / entry.name, target_is_directory=entry.is_dir())
            except OSError:               # no symlinks (e.g. Windows without the privilege): copy
                (shutil.copytree if entry.is_dir() else shutil.copy2)(entry, tmp / entry.name)
    out = tmp / "SystemStructure.ssd"
    tree.write(str(out), xml_declaration=True, encoding="UTF-8")
    return out


def simulate_libcosim(ssp_path, variant: str | None = None, controller_fmu=None, stop: float | None = None,
                      step: float | None = 1e-3, overrides: dict | None = None, keep_bindings: bool = True,
                      record: list | None = None, apply_parameters: bool = True,
                      log_level: str | None = "warning") -> Result:
    """Run the SSP (`.ssp` archive or SSD folder) in libcosim; a Result like usmforce.cosim.master's.

    variant: controller variant (its .ssd; None = SystemStructure.ssd). controller_fmu: replaces
    the controller component's FMU (keep_bindings=False drops the controller's bindings, as in
    component_specs). stop: end time [s] (default: the SSD's DefaultExperiment stopTime).
    step: communication step [s], a whole number of ns; None = libcosim takes it from the SSD's
    osp:FixedStepAlgorithm annotation (checked against the samples' times). overrides: {component: {name: value}}.
    record: "<component>.<output>" names (default: every connector output, SSD order).
    log_level: libcosim's global console log level ("trace" ... "fatal"; None leaves it alone).
    Raises SimulationError (with the rows computed so far) if a step fails; SspError, FmuError,
    ValueError for bad input; LibcosimError if libcosim cannot build the execution.
    """
    CosimExecution, CosimObserver, CosimLogging, last_error, libcosimc = _libcosimpy()
    if log_level is not None:
        CosimLogging.log_output_level(CosimLogging.CosimLogLevel[log_level.upper()])
    archive = Path(ssp_path)
    with SspFolder(archive) as folder, tempfile.TemporaryDirectory(prefix="usmforce_libcosim_") as tmp:
        desc = folder.ssd(variant)
        annotated_step, threads = annotated_algorithm(desc.path)
        if step is None:
            step = annotated_step
            if step is None:
                raise SspError(f"{desc.path}: no osp:FixedStepAlgorithm annotation in its DefaultExperiment; give step")
        step_ns = _step_ns(step)
        specs = component_specs(desc, overrides, controller_fmu=controller_fmu, keep_bindings=keep_bindings)
        start = desc.start
        stop = desc.stop if stop is None else stop
        n_steps = step_count(start, stop, step, minimum=1)
        # libcosim takes the step from the annotation: given a step_size instead, it would step the
        # FMUs in worker threads (see usmforce/ssp/write.py), so a differing step means a copy
        unchanged = (controller_fmu is None and threads == 0 and annotated_step is not None
                     and _step_ns(annotated_step) == step_ns)
        if not unchanged:
            ssd = _ssd_copy(desc.path, folder.root, Path(tmp), step_ns, controller_fmu, keep_bindings)
        elif variant is None and archive.is_file():
            ssd = archive                 # libcosim opens the archive and its SystemStructure.ssd itself
        else:
            ssd = desc.path
        try:
            ex = CosimExecution.from_ssp_file(str(ssd))
        except AssertionError:
            raise LibcosimError(f"libcosim cannot load {ssd}: {last_error()}") from None
        obs = None
        try:
            slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
            variables = {name: {v.name.decode(): v for v in ex.slave_variables(index)} for name, index in slaves.items()}
            for spec in specs:
                _set_initial_values(ex, ssd, spec, slaves, variables,
                                    spec.parameters if apply_parameters else (overrides or {}).get(spec.name, {}),
                                    last_error)
            wanted = record or [f"{s.name}.{o}" for s in specs for o in s.outputs]
            cols = _recorded_columns(wanted, slaves, variables)
            obs = CosimObserver.create_time_series(n_steps + 1)
            if not ex.add_observer(obs):
                raise LibcosimError(f"libcosim: cannot add an observer: {last_error()}")
            from libcosimpy.CosimEnums import CosimVariableType
            for index, ref in cols:
                obs.start_time_series(index, ref, CosimVariableType.REAL)
            with _console_copy() as log:  # libcosim prints the FMUs' messages; keep them for the error
                ok = ex.step(n_steps)
                error = None if ok else last_error()
            names = ["time"] + list(wanted)
            data = _samples(libcosimc(), obs, cols, n_steps + 1, step_ns, start, step, names)
            meta = {"mode": JACOBI, "tool": f"libcosim {libcosim_version()}", "ssd": str(ssd), "step": step,
                    "start": start, "stop": stop}
            if not ok or len(data) != n_steps + 1:
                raise _stopped(ssd, names, data, meta, n_steps, start, step,
                               " ".join(error.split()) if not ok else f"libcosim returned {len(data)} of {n_steps + 1} samples",
                               log.text())
            return Result(names, data, meta)
        finally:
            del ex                        # frees the FMU instances before the folder goes away
            del obs


def _set_initial_values(ex, ssd, spec, slaves: dict, variables: dict, values: dict, last_error) -> None:
    """The component's parameter values as libcosim initial values (Real and Integer only)."""
    if spec.name not in slaves:
        raise LibcosimError(f"{ssd}: libcosim has no component {spec.name!r} (it has {', '.join(slaves)})")
    for pname, value in values.items():
        v = variables[spec.name][pname]
        if v.type == _REAL:
            ok = ex.real_initial_value(slaves[spec.name], v.reference, float(value))
        elif v.type == _INTEGER:
            ok = ex.integer_initial_value(slaves[spec.name], v.reference, int(value))
        else:
            raise SspError(f"{spec.name}.{pname}: only Real and Integer parameters are supported")
        if not ok:
            raise LibcosimError(f"libcosim refused {spec.name}.{pname} = {value!r}: {last_error()}")


def _recorded_columns(wanted: list, slaves: dict, variables: dict) -> list:
    """(slave index, value reference) of each "<component>.<output>" to record: Real outputs only."""
    cols = []
    for w in wanted:
        comp, _, var = w.partition(".")
        v = variables.get(comp, {}).get(var)
        if v is None or v.causality != _CAUSALITY_OUTPUT or v.type != _REAL:
            raise FmuError(f"cannot record {w!r}: no such Real output")
        cols.append((slaves[comp], v.reference))
    return cols


def _stopped(ssd, names: list, data, meta: dict, n_steps: int, start: float, step: float, why: str,
             console: str) -> SimulationError:
    """The SimulationError of a run libcosim ended early, with the rows so far and the FMUs' last messages."""
    meta["failed_at_row"] = len(data)
    fmu_msgs = [line[line.index("[FMI status="):] for line in console.splitlines() if "[FMI status=" in line]
    more = f"; the FMUs said: {' | '.join(fmu_msgs[-3:])}" if fmu_msgs else ""
    return SimulationError(f"libcosim ({ssd}): the run stopped at t = {start + max(len(data) - 1, 0) * step:.6g} s "
                           f"after {max(len(data) - 1, 0)} of {n_steps} steps: {why}{more}", Result(names, data, meta))


class _console_copy:
    """Copy what is written to file descriptors 1 and 2 (libcosim's console log goes to stdout)
    while the block runs, and pass it on to them afterwards: nothing is lost."""

    def __enter__(self):
        import sys
        sys.stdout.flush()
        sys.stderr.flush()
        self._saved = {}
        for fd in (1, 2):
            f = tempfile.TemporaryFile()
            self._saved[fd] = (os.dup(fd), f)
            os.dup2(f.fileno(), fd)
        return self

    def __exit__(self, *exc):
        self._text = ""
        for fd, (saved, f) in self._saved.items():
            os.dup2(saved, fd)
            os.close(saved)
            f.seek(0)
            data = f.read()
            f.close()
            os.write(fd, data)
            self._text += data.decode("utf-8", "replace")
        return False

    def text(self) -> str:
        return self._text


def _samples(lib, obs, cols, n_rows, step_ns, start, step, names) -> np.ndarray:
    """Rows from the time-series observer; only the steps every column has, checked for time."""
    fn = lib.cosim_observer_slave_get_real_samples
    fn.restype = ctypes.c_int64
    fn.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t,
                   ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64), ctypes.POINTER(ctypes.c_int64)]
    ptr = ctypes.cast(obs.ptr(), ctypes.c_void_p)
    values = (ctypes.c_double * n_rows)()
    steps = (ctypes.c_int64 * n_rows)()
    times = (ctypes.c_int64 * n_rows)()
    start_ns = round(start * NS_PER_S)
    columns = []
    for c, (index, ref) in enumerate(cols, 1):
        got = fn(ptr, index, ref, 0, n_rows, values, steps, times)
        if got < 0:                       # no sample at all (the run failed in its initialisation)
            got = 0
        s, t = np.frombuffer(steps, np.int64)[:got], np.frombuffer(times, np.int64)[:got]
        if not (np.array_equal(s, np.arange(got)) and np.array_equal(t, start_ns + s * step_ns)):
            raise LibcosimError(f"libcosim: samples of {names[c]} are not at steps 0, 1, ... of {step_ns} ns")
        columns.append(np.frombuffer(values, np.float64)[:got].copy())
    rows = min((len(c) for c in columns), default=0)
    data = np.empty((rows, len(cols) + 1))
    data[:, 0] = start + np.arange(rows) * step    # the project's time stamps t0 + k h (master.py)
    for c, col in enumerate(columns, 1):
        data[:, c] = col[:rows]
    return data
