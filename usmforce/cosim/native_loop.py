"""The compiled stepping loop: the schedule of usmforce.cosim.schedule run in C (issue 15, item 4).

`usmforce/cosim/c/stepper.c`, called through ctypes, runs N steps of the Gauss-Seidel or Jacobi
schedule on the FMU instances the master made (the same components, the same fmi2SetReal,
fmi2DoStep and fmi2GetReal pointers the bound StepCalls of usmforce.fmi.fmu hold, the same input
and output arrays) and writes every row into the recorder's numpy array. It gives exactly the
rows of the Python loop (usmforce.cosim.stepping), bit for bit: time from the integer counter
(t_k = start + k h, compiled with -ffp-contract=off), the wiring, the timing options (delays: a
ring-buffer FIFO per delayed input filled from the master's FIFO; zero_start and zero_inputs:
the schedule's special steps), the finiteness check and every fmi2Status. On a failure the C
loop stops and returns the step, the unit, the call and the time; the error raised here is the
Python loop's (FmuInstance.step_failed, schedule.check_finite), so the master's SimulationError
has the same text and keeps the same rows. Progress: the C loop runs in blocks between the
progress points (usmforce.cosim.stepping.segments), at most BLOCK steps per call so that Ctrl-C
is seen.

Which loop runs (`simulate(..., loop=...)`, default the environment variable USMFORCE_LOOP, else
"auto"):
- "python": the Python loop (the reference);
- "compiled": this loop; builds the library if it is missing; an error if it cannot (no
  compiler, the compiler failed) or if a per-step call is not a plain C function (e.g. a Python
  wrapper);
- "auto": this loop when the library is built and every per-step call is a plain C function
  pointer with the exact arguments StepCalls binds; otherwise the Python loop (a DEBUG log line
  says why). Both flavours of FMU qualify.

The library: `usmforce build` compiles it (build_library) into the user's private cache,
usmforce.paths.native_loop_library(tag): ~/.cache/usmforce/usmforce_loop-<tag>.so ($XDG_CACHE_HOME),
tag a hash of the source and the flags, so a changed source is never run from a stale binary. It is
never looked for in the working folder, and it is loaded only from a folder and a file that belong to
the user and that nobody else may write to (private_path): whoever prepares a folder cannot have their
code run by usmforce.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from usmforce import paths
from usmforce.errors import SettingError, UsmforceError
from usmforce.fmi.fmu import FmuError
from usmforce.cosim.schedule import SET, check_finite
from usmforce.cosim.stepping import StepFailure, Stopped, segments

LOOPS = ("auto", "python", "compiled")
ENV = "USMFORCE_LOOP"
SOURCE = Path(__file__).resolve().parent / "c" / "stepper.c"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra"]
LDFLAGS = ["-shared", "-lm"]
BLOCK = 1 << 16        # steps per C call at most (Ctrl-C is handled between calls)

_LOG = logging.getLogger("usmforce.cosim.native_loop")
_CALL_SET, _CALL_DOSTEP, _CALL_GET, _NONFINITE = 1, 2, 3, 4
_VP, _INT, _SIZE, _DBL, _I64 = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t, ctypes.c_double, ctypes.c_int64


class LoopUnavailable(UsmforceError):
    """loop="compiled" was asked for and cannot run (no compiler, a failed compile, a call that is
    not a plain C function)."""


class _Unit(ctypes.Structure):
    _fields_ = [("component", _VP), ("set_real", _VP), ("do_step", _VP), ("get_real", _VP),
                ("in_vr", _VP), ("n_in", _SIZE), ("inp", _VP), ("out_vr", _VP), ("n_out", _SIZE), ("out", _VP),
                ("h", _DBL), ("no_prior", _INT), ("n_copies", _INT), ("copy_dst", _VP), ("copy_src", _VP),
                ("n_fifos", _INT), ("fifo_input", _VP), ("fifo_len", _VP), ("fifo_buf", _VP), ("fifo_head", _VP)]


class _Op(ctypes.Structure):
    _fields_ = [("kind", _INT), ("unit", _INT), ("n_zeros", _INT), ("zeros", _VP)]


class _Loop(ctypes.Structure):
    _fields_ = [("n_units", _INT), ("units", _VP), ("start", _DBL), ("step", _DBL), ("data", _VP), ("width", _I64),
                ("col_src", _VP), ("fail_step", _I64), ("fail_unit", _INT), ("fail_call", _INT),
                ("fail_status", _INT), ("fail_t", _DBL)]


def resolve(loop: str | None) -> str:
    """The loop to use: `loop`, else $USMFORCE_LOOP, else "auto"; SettingError for another name."""
    name = loop if loop is not None else (os.environ.get(ENV) or "auto")
    if name not in LOOPS:
        where = f"loop = {name!r}" if loop is not None else f"{ENV}={name!r}"
        raise SettingError(f"{where}: use one of {', '.join(map(repr, LOOPS))}")
    return name


def compiler() -> str | None:
    """$CC, else gcc, else cc (the compiler the native FMUs are built with); None if there is none."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


@functools.lru_cache(maxsize=None)
def tag() -> str:
    """A hash of stepper.c and the flags (read once per process)."""
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update("\0".join(CFLAGS + LDFLAGS).encode())
    return h.hexdigest()[:12]


def library_path() -> Path:
    return paths.native_loop_library(tag())


def private_path(path: Path, what: str) -> None:
    """LoopUnavailable unless `path` belongs to this user and neither its group nor others may write to it."""
    st = path.stat()
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise LoopUnavailable(f"{what} {path} belongs to another user (uid {st.st_uid}): not used")
    if st.st_mode & 0o022:
        raise LoopUnavailable(f"{what} {path} is writable by its group or by others (mode {st.st_mode & 0o777:o}): "
                              f"not used; `chmod go-w {path}` if it is yours")


def private_cache(folder: Path) -> Path:
    """The cache folder, created private (0700) if missing, and checked (private_path)."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    private_path(folder, "the compiled loop's cache folder")
    return folder


def build_library(dest: Path | None = None) -> Path:
    """Compile stepper.c into `dest` (default library_path(), in the private cache); stale builds beside it
    are removed. UsmforceError with the compiler's output if there is no compiler or it fails."""
    dest = Path(dest) if dest is not None else library_path()
    cc = compiler()
    if not cc:
        raise LoopUnavailable("the compiled loop needs a C compiler: install gcc (or set CC)")
    private_cache(dest.parent)
    fd, tmp = tempfile.mkstemp(prefix=".usmforce_loop-", suffix=".so", dir=dest.parent)
    os.close(fd)
    cmd = [cc, *CFLAGS, "-o", tmp, str(SOURCE), *LDFLAGS]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise LoopUnavailable(f"compiling the stepping loop failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
        os.replace(tmp, dest)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for stale in dest.parent.glob("usmforce_loop-*.so"):
        if stale.name != dest.name:
            stale.unlink(missing_ok=True)
    return dest


@functools.lru_cache(maxsize=None)
def _open(path: str):
    lib = ctypes.CDLL(path)
    sizes = (_I64 * 3)()
    lib.usl_layout(sizes)
    if tuple(sizes) != (ctypes.sizeof(_Unit), ctypes.sizeof(_Op), ctypes.sizeof(_Loop)):
        raise OSError(f"{path}: structure sizes {tuple(sizes)} differ from the Python side's")
    for name in ("usl_steps", "usl_point"):
        getattr(lib, name).restype = _INT
    return lib


_SAID: set = set()


def _debug_once(text: str) -> None:
    if text not in _SAID:
        _SAID.add(text)
        _LOG.debug("%s", text)


def library(build: bool = False):
    """The loaded loop library, or None if it is not built (build=True: build it, or LoopUnavailable)."""
    if not SOURCE.is_file():      # an installation without the package data usmforce/cosim/c/*.c
        if build:
            raise LoopUnavailable(f"the compiled loop's source {SOURCE} is not installed")
        _debug_once(f"compiled loop unavailable ({SOURCE} is not installed): the Python loop runs")
        return None
    path = library_path()
    try:
        if not path.is_file():
            if not build:
                _debug_once(f"compiled loop not built ({path} missing; `usmforce build` makes it): the Python loop runs")
                return None
            build_library(path)
        private_cache(path.parent)
        private_path(path, "the compiled loop")
    except LoopUnavailable as exc:
        if build:
            raise
        _LOG.warning("%s: the Python loop runs", exc)
        return None
    try:
        return _open(str(path))
    except OSError as exc:
        if build:
            raise LoopUnavailable(f"cannot load the compiled loop {path}: {exc}") from None
        _debug_once(f"cannot load the compiled loop {path} ({exc}): the Python loop runs")
        return None


class NotCompilable(Exception):
    """A per-step call is not a plain C function pointer with StepCalls' exact arguments."""


def _pointer(call, name: str, unit: str) -> int:
    if not isinstance(call, functools.partial) or call.keywords:
        raise NotCompilable(f"{unit}: {name} is not a bound C function")
    try:
        address = ctypes.cast(call.func, _VP).value
    except (ctypes.ArgumentError, TypeError):
        raise NotCompilable(f"{unit}: {name} is not a C function pointer") from None
    if not address:
        raise NotCompilable(f"{unit}: {name} is a NULL pointer")
    return address


def _values_call(call, name: str, u, values) -> tuple:
    """(function, value references) of a bound fmi2SetReal / fmi2GetReal on `values`."""
    address = _pointer(call, name, u.name)
    args = call.args
    if (len(args) != 4 or type(args[0]) is not _VP or type(args[2]) is not _SIZE or args[3] is not values
            or not isinstance(args[1], ctypes.Array) or args[1]._type_ is not ctypes.c_uint
            or args[2].value != len(values) or len(args[1]) != len(values)):
        raise NotCompilable(f"{u.name}: {name} is not bound to (component, value references, count, values)")
    return address, args[0].value, args[1]


class CompiledLoop:
    """The C loop set up on the master's units, schedule and recorder (see the module docstring)."""

    def __init__(self, lib, units: list, schedule, recorder, clock, start: float, step: float):
        self.lib, self.units, self.schedule, self.clock = lib, units, schedule, clock
        self.start, self.step = start, step
        keep = self._keep = []          # every ctypes object the C side points into
        index = {id(u): i for i, u in enumerate(units)}
        cunits = (_Unit * len(units))()
        keep.append(cunits)
        for cu, u in zip(cunits, units):
            self._bind_unit(cu, u, clock, step, keep)
        cols = (_VP * max(1, len(recorder.columns)))(
            *[ctypes.addressof(u.calls.out) + 8 * j for u, j in recorder.columns])
        keep.append(cols)
        data = recorder.data
        if not (data.flags.c_contiguous and data.dtype.kind == "f" and data.itemsize == 8):
            raise NotCompilable("the recorder's array is not C-contiguous float64")
        self._data = data
        self.loop = _Loop(n_units=len(units), units=ctypes.addressof(cunits), start=start, step=step,
                          data=data.ctypes.data, width=recorder.width, col_src=ctypes.addressof(cols))
        self.normal = tuple(self._ops(ops, index) for ops in schedule.ops)
        self.special = {k: tuple(self._ops(ops, index) for ops in pair) for k, pair in schedule.special_ops.items()}

    @staticmethod
    def _bind_unit(cu, u, clock, step: float, keep: list) -> None:
        if u.inst.fmi != 2:   # stepper.c calls fmi2SetReal, fmi2DoStep, fmi2GetReal with their arguments
            raise NotCompilable(f"{u.name}: an FMI 3.0 FMU; the compiled loop calls FMI 2.0's functions")
        calls = u.calls
        do = calls.do_step
        cu.do_step = _pointer(do, "fmi2DoStep", u.name)
        a = do.args
        if (len(a) != 4 or type(a[0]) is not _VP or a[1] is not clock or type(a[2]) is not _DBL
                or a[2].value != step or type(a[3]) is not _INT):
            raise NotCompilable(f"{u.name}: fmi2DoStep is not bound to (component, clock, step, flag)")
        cu.component, cu.h, cu.no_prior = a[0].value, a[2].value, a[3].value
        if calls.set_inputs is not None:
            cu.set_real, component, vr = _values_call(calls.set_inputs, "fmi2SetReal", u, calls.inp)
            cu.in_vr, cu.n_in, cu.inp = ctypes.addressof(vr), len(calls.inp), ctypes.addressof(calls.inp)
            if component != cu.component:
                raise NotCompilable(f"{u.name}: fmi2SetReal is bound to another component")
        if calls.get_outputs is not None:
            cu.get_real, component, vr = _values_call(calls.get_outputs, "fmi2GetReal", u, calls.out)
            cu.out_vr, cu.n_out, cu.out = ctypes.addressof(vr), len(calls.out), ctypes.addressof(calls.out)
            if component != cu.component:
                raise NotCompilable(f"{u.name}: fmi2GetReal is bound to another component")
        if u.copies and calls.set_inputs is None:
            raise NotCompilable(f"{u.name}: wired inputs without fmi2SetReal")
        dst = (_INT * max(1, len(u.copies)))(*[c.index for c in u.copies])
        src = (_VP * max(1, len(u.copies)))(*[ctypes.addressof(c.source.calls.out) + 8 * c.out_index
                                              for c in u.copies])
        cu.n_copies, cu.copy_dst, cu.copy_src = len(u.copies), ctypes.addressof(dst), ctypes.addressof(src)
        n = max(1, len(u.fifos))
        f_in, f_len, f_buf, f_head = (_INT * n)(), (_INT * n)(), (_VP * n)(), (_INT * n)()
        for f, (i, q, d) in enumerate(u.fifos):
            if len(q) != d:
                raise NotCompilable(f"{u.name}: the FIFO of input {i} holds {len(q)} values, not {d}")
            ring = (_DBL * d)(*q)         # oldest first, as the deque pops them
            keep.append(ring)
            f_in[f], f_len[f], f_buf[f] = i, d, ctypes.addressof(ring)
        cu.n_fifos = len(u.fifos)
        cu.fifo_input, cu.fifo_len = ctypes.addressof(f_in), ctypes.addressof(f_len)
        cu.fifo_buf, cu.fifo_head = ctypes.addressof(f_buf), ctypes.addressof(f_head)
        keep += [dst, src, f_in, f_len, f_buf, f_head]

    def _ops(self, ops, index: dict) -> tuple:
        arr = (_Op * max(1, len(ops)))()
        for c, op in zip(arr, ops):
            zeros = (_INT * max(1, len(op.zeros)))(*op.zeros)
            self._keep.append(zeros)
            c.kind, c.unit, c.n_zeros, c.zeros = (0 if op.kind == SET else 1), index[id(op.unit)], len(op.zeros), \
                ctypes.addressof(zeros)
        self._keep.append(arr)
        return ctypes.byref(arr), len(ops)

    def run(self, n_steps: int, progress=None) -> None:
        """Steps 0 .. n_steps, as usmforce.cosim.stepping.run; StepFailure (with the step) on a failure."""
        lib, ref = self.lib, ctypes.byref(self.loop)
        special = self.special
        for a, b, is_special, report in segments(n_steps, special, progress.points() if progress is not None else ()):
            (before, nb), (after, na) = special[a] if is_special else self.normal
            for c0 in range(a, b, BLOCK):
                if lib.usl_steps(ref, before, nb, after, na, _I64(c0), _I64(min(b, c0 + BLOCK))):
                    self._raise()
            if report and not progress.report(b - 1):
                self.clock.value = self.start + b * self.step   # where the Python loop leaves it
                raise Stopped(b)
        (before, nb), _ = special[n_steps] if n_steps in special else self.normal
        if lib.usl_point(ref, before, nb, _I64(n_steps)):
            self._raise()
        self.clock.value = self.start + n_steps * self.step     # where the Python loop leaves it

    def _raise(self):
        L = self.loop
        u, t, status, call = self.units[L.fail_unit], L.fail_t, L.fail_status, L.fail_call
        self.clock.value = t
        if call == _CALL_SET:
            exc = u.inst.step_failed(status, t, u.inst.calls["set_real"])
        elif call == _CALL_DOSTEP:
            exc = u.inst.step_failed(status, t)
        elif call == _CALL_GET:
            exc = u.inst.step_failed(status, t, f"{u.inst.calls['get_real']}({', '.join(u.calls.outputs)})")
        else:
            try:
                check_finite(u, t)
                exc = FmuError(f"FMU {u.name!r}: the compiled loop saw a non-finite output at t = {t:.6g} s")
            except FmuError as found:
                exc = found
        raise StepFailure(str(exc), L.fail_step) from None


def compiled_loop(loop: str, lib, units: list, schedule, recorder, clock, start: float, step: float):
    """A CompiledLoop for `loop` ("auto" or "compiled", resolved) and a library from library(), or None
    for the Python loop; LoopUnavailable if "compiled" cannot run on these units."""
    if loop == "python" or lib is None:
        return None
    try:
        return CompiledLoop(lib, units, schedule, recorder, clock, start, step)
    except NotCompilable as exc:
        if loop == "compiled":
            raise LoopUnavailable(f"loop='compiled' cannot run this system: {exc}") from None
        _LOG.debug("Python loop: %s", exc)
        return None
