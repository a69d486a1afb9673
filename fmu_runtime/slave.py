"""Table-driven pythonfmu slave base: the thin FMI layer shared by every usmforce FMU.

A subclass names its variable table (`VARIABLES`, a tuple of `usmforce.interface.Var`) and
implements `make_core(params)` and `step(t, h)`. This base registers the variables, checks
every parameter value as it is set (an invalid value logs its reason and returns fmi2Error),
builds the core at the end of initialisation, refuses non-finite inputs, and writes the complete
modelDescription (units, descriptions, output dependencies) that pythonfmu alone does not.

No physics or control logic lives here. Shipped inside every FMU (see `usmforce.build`).
"""
from __future__ import annotations

import ctypes
import datetime
import json
import math
import operator
import weakref
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from .interface import BASE_UNITS, INPUT, INTEGER, OUTPUT, PARAMETER, ParameterError, Var

INSTANTIATED, INIT, STEP, TERMINATED = "Instantiated", "Initialization Mode", "Step Mode", "Terminated"
#: the states each call is allowed in (FMI 2.0 section 4.2.4; the native flavour's table in usmf_fmi2.c).
#: fmi2GetReal/fmi2GetInteger are not restricted here: pythonfmu itself reads values in Instantiated
#: (start values at registration, the modelDescription writer); the native flavour refuses them there.
ALLOWED = {
    "fmi2SetupExperiment": {INSTANTIATED},
    "fmi2EnterInitializationMode": {INSTANTIATED},
    "fmi2ExitInitializationMode": {INIT},
    "fmi2Terminate": {STEP},
    "fmi2SetReal": {INSTANTIATED, INIT, STEP},
    "fmi2SetInteger": {INSTANTIATED, INIT, STEP},
    "fmi2DoStep": {STEP},
}
SET_REAL_ALLOWED = ALLOWED["fmi2SetReal"]
#: a step must start where the last one ended, within this relative tolerance of the scale of the
#: run's times, the larger of |that time| and |the start time| (the rounding of a master computing
#: t_k = t0 + k h); not of the new step size, which would let a huge h stretch it (usmf_core.c)
STEP_TOLERANCE = 1e-9


class SlaveFault(RuntimeError):
    """Raised inside a slave after logging the reason; pythonfmu turns it into fmi2Fatal."""


def _donate_reference(obj) -> None:
    """Add one reference to obj that nobody will release (a deliberate, bounded leak)."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


#: every live slave instance, for the refusals pythonfmu calls on the class (see _refuse_in_class)
_LIVE = weakref.WeakSet()


class TableSlave(Fmi2Slave):
    """Abstract base; subclasses set VARIABLES, DESCRIPTION and implement make_core / step.

    Every refused call goes through fail() (or _refuse_in_class for the calls pythonfmu makes on the
    class): none of pythonfmu's own methods that raise (its typed getters and setters, its JSON state
    parser) is reached, since pythonfmu 0.7's error path after them crashes the host within a few calls.
    """

    VARIABLES: tuple = ()
    DESCRIPTION = ""
    #: True for models whose outputs depend directly on the inputs (controllers).
    FEEDTHROUGH = False
    #: the outputs after initialisation are computed from the parameters (publish() after the core
    #: is built); False: they keep their start values until the first step (the InitialUnknowns'
    #: dependencies: every parameter, or none)
    INITIAL_FROM_PARAMETERS = True

    author = "usmforce developers"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _LIVE.add(self)
        self.description = self.DESCRIPTION
        self.core = None
        self._mode = INSTANTIATED
        self._time = 0.0          # the communication point the outputs belong to
        self._start_time = 0.0    # setupExperiment's start time: the scale of the step tolerance
        self._previewed = False   # the outputs hold the values of the current parameters at t0
        self._value = {v.name: (int(v.start) if v.type == INTEGER else float(v.start)) for v in self.VARIABLES}
        self._inputs = [v.name for v in self.VARIABLES if v.causality == INPUT]
        self._outputs = [v.name for v in self.VARIABLES if v.causality == OUTPUT]
        self._real_names, self._real_setters = [], []
        for var in self.VARIABLES:
            sv = self._make_variable(var)
            self.register_variable(sv)
            real = var.type != INTEGER
            self._real_names.append(var.name if real else None)
            self._real_setters.append(sv.setter if real else None)
        # value reference -> name: every Real variable, and the Real inputs (what a step sets and gets)
        self._real_by_vr = {vr: v.name for vr, v in enumerate(self.VARIABLES) if v.type != INTEGER}
        self._real_inputs = {vr: v.name for vr, v in enumerate(self.VARIABLES)
                             if v.type != INTEGER and v.causality == INPUT}
        # the outputs' values as a tuple, in the order of _outputs (one C call: a step's snapshot)
        get = operator.itemgetter(*self._outputs) if self._outputs else (lambda value: ())
        self._output_values = (lambda value, get=get: (get(value),)) if len(self._outputs) == 1 else get

    # -- registration ---------------------------------------------------------------------------
    def _make_variable(self, var: Var):
        name = var.name
        value = self._value

        def getter(name=name):
            return value[name]

        if var.causality == PARAMETER:
            causality, variability, initial = Fmi2Causality.parameter, Fmi2Variability.fixed, None
            setter = self._parameter_setter(var)
        elif var.causality == INPUT:
            causality, variability, initial = Fmi2Causality.input, Fmi2Variability.continuous, None
            setter = self._input_setter(var)
        else:
            # calculated, not exact: the value at t0 is computed from the parameters (sensor models,
            # preload, ...) in Initialization Mode, so a start value would be a false promise
            causality, variability, initial = Fmi2Causality.output, Fmi2Variability.continuous, Fmi2Initial.calculated
            setter = None
        cls = Integer if var.type == INTEGER else Real
        return cls(name, causality=causality, variability=variability, initial=initial,
                   description=var.description, getter=getter, setter=setter)

    def _parameter_setter(self, var: Var):
        def setter(v, var=var):
            self._check_parameter(var, v)
            self._value[var.name] = int(v) if var.type == INTEGER else float(v)
            self._previewed = False  # outputs read in Initialization Mode are computed again
        return setter

    def _check_parameter(self, var: Var, v) -> None:
        msg = var.check(v)
        if msg:
            self.fail(f"invalid parameter: {msg}")

    def _input_setter(self, var: Var):
        def setter(v, name=var.name):
            self._check_input(name, v)
            self._value[name] = float(v)
        return setter

    def _check_input(self, name: str, v) -> None:
        v = float(v)
        if not math.isfinite(v):
            self.fail(f"input {name} = {v!r} is not finite; refused (last finite value kept)")

    def _allow(self, call: str) -> None:
        if self._mode not in ALLOWED[call]:
            self.fail(f"{call} is not allowed in state {self._mode}")

    def _check_vrs(self, vrs, call: str, integer: bool = None) -> None:
        """Every value reference names a variable (pythonfmu may pass 0xFFFFFFFF as -1: never an index) of the
        call's type (`integer`: True for fmi2*Integer, False for fmi2*Real; the native flavour's check_vrs)."""
        n = len(self.VARIABLES)
        for vr in vrs:
            if not 0 <= vr < n:
                self.fail(f"{call}: no variable has value reference {vr & 0xFFFFFFFF}")
            var = self.VARIABLES[vr]
            if integer is not None and (var.type == INTEGER) != integer:
                self.fail(f"{call}: variable {var.name} (value reference {vr}) is not "
                          f"{'an Integer' if integer else 'a Real'}")

    def _publish_checked(self, when: str) -> None:
        """publish(); the outputs are kept only if all are finite (no NaN is given with OK)."""
        before = self._output_values(self._value)
        self._guarded(when, self.publish)
        bad = self._nonfinite_output(before)
        if bad:
            self.fail(f"{when}: output {bad[0]} = {bad[1]!r} is not finite")

    def _nonfinite_output(self, before: tuple):
        """None if every output is finite; else (name, value) of the first that is not, and the outputs are put
        back to `before` (their values in the order of _outputs)."""
        value, isfinite = self._value, math.isfinite
        for n in self._outputs:
            if not isfinite(value[n]):
                bad = n, value[n]
                value.update(zip(self._outputs, before))
                return bad
        return None

    def fail(self, msg: str):
        """Log `msg` through the FMI logger with status error and abort the current FMI call."""
        self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)
        # pythonfmu 0.7.0 turns the exception into fmi2Fatal and, on the way, releases its references
        # to the slave class, this instance and its log queue once more than it took (its handler
        # cleans them and fmi2FreeInstance cleans them again); a later garbage collection would free
        # live objects and crash the host. Give each of them the reference that will be taken.
        for obj in (self, type(self), self.log_queue):
            _donate_reference(obj)
        raise SlaveFault(msg)

    @classmethod
    def _refuse_in_class(cls, msg: str):
        """fail() for the calls pythonfmu makes on the class (fmi2DeSerializeFMUstate, the state's size and
        bytes), which do not say which instance they are for: pythonfmu's error path then still releases
        the calling instance's references (class, instance, log queue). Each live instance of the class is
        given them: the caller is among them; any other instance of this class in the process keeps one
        reference too many (it is never freed: a bounded leak, against a crash). No instance's log queue
        is known, so the reason is in the exception, which pythonfmu logs with status fatal."""
        _donate_reference(cls)
        for inst in list(_LIVE):
            if type(inst) is cls:
                _donate_reference(inst)
                _donate_reference(inst.log_queue)
        raise SlaveFault(msg)

    def _guarded(self, what: str, fn, *args):
        """Run fn; any unexpected exception becomes a logged failure (never a raw traceback)."""
        try:
            return fn(*args)
        except SlaveFault:
            raise
        except Exception as exc:  # a bug in a core: report it through the FMI logger
            self.fail(f"{what}: {type(exc).__name__}: {exc}")

    # -- life cycle -----------------------------------------------------------------------------
    def parameters(self) -> dict:
        return {v.name: self._value[v.name] for v in self.VARIABLES if v.causality == PARAMETER}

    def _initial_core(self):
        try:
            return self.make_core(self.parameters())
        except ParameterError as exc:
            self.fail(f"invalid parameters: {exc}")
        except Exception as exc:
            self.fail(f"initialisation: {type(exc).__name__}: {exc}")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._allow("fmi2SetupExperiment")
        if not math.isfinite(start_time):
            self.fail(f"fmi2SetupExperiment: start time {start_time!r} s is not finite")
        if stop_time is not None and not (math.isfinite(stop_time) and stop_time >= start_time):
            self.fail(f"fmi2SetupExperiment: stop time {stop_time!r} s is not finite and >= the start time "
                      f"{start_time!r} s")
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0.0):
            self.fail(f"fmi2SetupExperiment: tolerance {tolerance!r} is not finite and > 0")
        self._time = self._start_time = start_time
        self._previewed = False

    def enter_initialization_mode(self):
        self._allow("fmi2EnterInitializationMode")
        self._mode = INIT

    def _preview(self):
        """Outputs read in Initialization Mode: the values the FMU will have at t0 after it.

        Building a core is deterministic in the parameters (its noise generators are seeded), so
        a core built here and the one exit_initialization_mode builds give the same outputs; the
        preview core is dropped, so the run after initialisation is exactly as without it.
        """
        core = self._initial_core()
        self.core = core
        try:
            self._publish_checked("initialisation")
        finally:
            self.core = None
        self._previewed = True

    def exit_initialization_mode(self):
        self._allow("fmi2ExitInitializationMode")
        self.core = self._initial_core()
        self._publish_checked("initialisation")
        self._mode = STEP

    def do_step(self, current_time: float, step_size: float) -> bool:
        # what the call brings in, in one test; _refuse_step gives the reason (no text is formatted per step)
        last = self._time   # a step starts where the last one ended (exactly, or within the tolerance)
        if (self._mode != STEP or not step_size > 0.0
                or (current_time != last
                    and not abs(current_time - last) <= STEP_TOLERANCE * max(abs(last), abs(self._start_time)))
                or current_time + step_size == current_time):
            self._refuse_step(current_time, step_size)
        value, outputs, isfinite = self._value, self._outputs, math.isfinite
        before = self._output_values(value)
        try:
            self.step(current_time, step_size)
            self.publish()
        except SlaveFault:
            raise
        except Exception as exc:  # a bug or a divergence in a core: report it through the FMI logger
            self.fail(f"step at t = {current_time:.6g} s: {type(exc).__name__}: {exc}")
        for n in outputs:   # kept only if all are finite (no NaN is given with OK)
            if not isfinite(value[n]):
                bad = self._nonfinite_output(before)
                self.fail(f"step at t = {current_time:.6g} s: output {bad[0]} = {bad[1]!r} is not finite")
        self._time = current_time + step_size
        return True

    def _refuse_step(self, current_time: float, step_size: float) -> None:
        """The reason do_step refuses a call, in the order of the checks."""
        if self._mode in (INSTANTIATED, INIT):
            self.fail("doStep called before initialisation")
        self._allow("fmi2DoStep")
        if not step_size > 0.0:
            self.fail(f"communication step size {step_size!r} s must be > 0")
        if not abs(current_time - self._time) <= STEP_TOLERANCE * max(abs(self._time), abs(self._start_time)):
            self.fail(f"doStep at t = {current_time!r} s: the last communication point is {self._time!r} s "
                      f"(a step starts where the last one ended)")
        self.fail(f"doStep at t = {current_time!r} s: communication step size {step_size!r} s does not advance "
                  f"the time (t + h == t)")

    def terminate(self):
        self._allow("fmi2Terminate")
        self._mode = TERMINATED

    # -- FMU state: not offered (canGetAndSetFMUstate="false") ------------------------------------
    # pythonfmu's default would save the variables only, not the core (a restored instance would step from
    # the wrong state), and its restore sets any attribute a (deserialized, crafted) state names. Its
    # fmi2DeSerializeFMUstate parses JSON into a state object in a method of the class (no instance):
    # a JSON body gives a state object, which setting refuses; any other body is refused there.
    def _get_fmu_state(self):
        self.fail("fmi2GetFMUstate is not supported by this FMU (canGetAndSetFMUstate=\"false\"; the native "
                  "flavour supports it)")

    def _set_fmu_state(self, state):
        self.fail("fmi2SetFMUstate is not supported by this FMU (canGetAndSetFMUstate=\"false\"; the native "
                  "flavour supports it)")

    @classmethod
    def _fmu_state_from_bytes(cls, state: bytes):
        try:
            return json.loads(state.decode("utf-8"))   # pythonfmu's format
        except (ValueError, RecursionError) as exc:     # UnicodeDecodeError and JSONDecodeError are ValueErrors
            cls._refuse_in_class(f"fmi2DeSerializeFMUstate: the {len(state)} bytes are not a state of this FMU "
                                 f"(not JSON: {type(exc).__name__}: {str(exc)[:200]})")

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except (TypeError, ValueError, RecursionError) as exc:
            cls._refuse_in_class(f"fmi2SerializeFMUstate: the state cannot be written as JSON "
                                 f"({type(exc).__name__}: {str(exc)[:200]})")

    # -- value access: every call checked here (pythonfmu's generic versions raise their own TypeError,
    # which crashes the host within a few calls, and check every variable's type per call) ------------------
    def get_real(self, vrs):
        if self._mode == INIT and not self._previewed:
            self._check_vrs(vrs, "fmi2GetReal", integer=False)
            self._preview()
        value, real = self._value, self._real_by_vr
        try:
            return [value[real[vr]] for vr in vrs]
        except KeyError:   # not a Real variable's value reference
            self._check_vrs(vrs, "fmi2GetReal", integer=False)   # fails with the reason
            raise

    def get_integer(self, vrs):
        self._check_vrs(vrs, "fmi2GetInteger", integer=True)
        if self._mode == INIT and not self._previewed:
            self._preview()
        value, variables = self._value, self.VARIABLES
        return [int(value[variables[vr].name]) for vr in vrs]

    def set_real(self, vrs, values):
        """All or nothing: every value is checked before any is stored. What a step sets, Real inputs with finite
        values, is checked in one pass; anything else goes through the full checks, for their messages."""
        inputs, isfinite = self._real_inputs, math.isfinite
        if self._mode in SET_REAL_ALLOWED:
            for vr, val in zip(vrs, values):
                if vr not in inputs or not isfinite(val):
                    break
            else:
                value = self._value
                for vr, val in zip(vrs, values):
                    value[inputs[vr]] = float(val)
                return
        self._allow("fmi2SetReal")
        self._check_values(vrs, values, "fmi2SetReal", integer=False)
        setters = self._real_setters
        for vr, val in zip(vrs, values):
            setters[vr](val)

    def set_integer(self, vrs, values):
        self._allow("fmi2SetInteger")
        self._check_values(vrs, values, "fmi2SetInteger", integer=True)
        for vr, val in zip(vrs, values):
            self.vars[vr].setter(val)

    def _no_variables_of(self, call: str, kind: str, vrs) -> list:
        """fmi2Get/SetBoolean and String: the models have none (the native flavour's message)."""
        if len(vrs):
            self.fail(f"{call}: {type(self).__name__} has no {kind} variables")
        return []

    def get_boolean(self, vrs):
        return self._no_variables_of("fmi2GetBoolean", "Boolean", vrs)

    def get_string(self, vrs):
        return self._no_variables_of("fmi2GetString", "String", vrs)

    def set_boolean(self, vrs, values):
        self._no_variables_of("fmi2SetBoolean", "Boolean", vrs)

    def set_string(self, vrs, values):
        self._no_variables_of("fmi2SetString", "String", vrs)

    def _check_values(self, vrs, values, call: str, integer: bool) -> None:
        self._check_vrs(vrs, call, integer)
        for vr, val in zip(vrs, values):
            var = self.VARIABLES[vr]
            if var.causality == PARAMETER:
                if self._mode not in (INSTANTIATED, INIT):
                    self.fail(f"{call}: parameter {var.name} is fixed: it can only be set before the end of "
                              f"initialisation")
                self._check_parameter(var, val)
            elif var.causality == INPUT:
                self._check_input(var.name, val)
            else:
                self.fail(f"{call}: {var.name} is an output: it cannot be set")

    def make_core(self, params: dict):  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, t: float, h: float):  # pragma: no cover - abstract
        """Advance the core over [t, t + h) with the inputs held (do_step then calls publish, once)."""
        raise NotImplementedError

    def publish(self):
        """Copy the core's outputs into the output variables (called after init and after each step)."""
        raise NotImplementedError

    # -- model description ----------------------------------------------------------------------
    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        # FMI 2.0 (section 2.2.1) asks for YYYY-MM-DDThh:mm:ssZ; pythonfmu writes ...+00:00
        now = datetime.datetime.now(datetime.timezone.utc)
        root.set("generationDateAndTime", now.strftime("%Y-%m-%dT%H:%M:%SZ"))
        reals = {}
        for sv in root.iter("ScalarVariable"):
            reals[sv.get("name")] = sv
        units = []
        for var in self.VARIABLES:
            child = reals[var.name][0]
            if var.type != INTEGER and child.get("start") is not None:
                # pythonfmu writes %.16g, which does not round-trip every double (a tuned gain
                # 0.29222706808625465 became 0.2922270680862546): then repr, which does
                start = float(var.start)
                if float(child.get("start")) != start:
                    child.set("start", repr(start))
            if var.type != INTEGER and var.unit:
                child.set("unit", var.unit)
                if var.unit not in units:
                    units.append(var.unit)
        if units:
            ud = Element("UnitDefinitions")
            for u in units:
                ue = SubElement(ud, "Unit", name=u)
                if u in BASE_UNITS:
                    SubElement(ue, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[u].items()})
            idx = list(root).index(root.find("CoSimulation")) + 1
            root.insert(idx, ud)
        # ModelStructure: outputs with their direct dependencies on inputs (FMI 2.0 section 2.2.8).
        index = {sv.get("name"): i + 1 for i, sv in enumerate(root.iter("ScalarVariable"))}
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = [v for v in self.VARIABLES if v.causality == OUTPUT]
        if outputs:
            node = SubElement(structure, "Outputs")
            deps = " ".join(str(index[n]) for n in self._inputs) if self.FEEDTHROUGH else ""
            for v in outputs:
                attrs = {"index": str(index[v.name]), "dependencies": deps}
                if deps:
                    attrs["dependenciesKind"] = " ".join("dependent" for _ in self._inputs)
                SubElement(node, "Unknown", attrs)
            # outputs are initial="calculated": FMI 2.0 lists them as InitialUnknowns, each with the
            # knowns it depends on in Initialization Mode (section 2.2.8: inputs, the variables with
            # initial="exact", the independent variable). Without the attribute it would depend on
            # every known, the inputs too, and an importer would see a start-up loop through the
            # controller (OMSimulator: "Alg. loop", solved with KINSOL). The outputs after
            # initialisation come from the core built from the parameters, never from an input:
            # they depend on the parameters (all: a core is built from all of them), or on nothing
            # (INITIAL_FROM_PARAMETERS False: the output keeps its start value until the first step)
            init = SubElement(structure, "InitialUnknowns")
            params = " ".join(str(index[v.name]) for v in self.VARIABLES if v.causality == PARAMETER)
            for v in outputs:
                SubElement(init, "Unknown", {"index": str(index[v.name]),
                                             "dependencies": params if self.INITIAL_FROM_PARAMETERS else ""})
        return root
