"""From an SSP (archive or folder) and a choice of variant/controller to the master's components.

Parameter values come from the SSD's bindings (.ssv files and inline sets, in order), then from
the caller's overrides. Every name is checked against the FMU's modelDescription, so a .ssv or a
scenario that sets a variable the FMU does not have is an error that names both (an override: a
ScenarioError with the close matches and the FMU's parameters).
"""
from __future__ import annotations

import re
from pathlib import Path

from usmforce.files import not_regular
from usmforce.errors import ScenarioError, close_matches, unknown_names
from usmforce.fmi.fmu import REAL_TYPES, FmuError, read_description
from usmforce.cosim.master import ComponentSpec
from usmforce.ssp.read import SspFolder, SystemDescription
from usmforce.ssp import SspError

#: The controller interface every controller FMU must have (README, "The FMUs elsewhere"): name -> (causality, unit).
CONTROLLER_INTERFACE = {"x": ("input", "m"), "f": ("input", "N"), "f_ref": ("input", "N"), "u": ("output", "V")}


def model_variables(fmu: Path) -> dict:
    """name -> fmpy ModelVariable of the FMU file (usmforce.fmi.fmu.read_description's errors)."""
    return {v.name: v for v in read_description(fmu).modelVariables}


#: The units a controller FMU from elsewhere may give an interface variable, by the interface's SI unit: name ->
#: the SI value of one of them (used when the FMU declares the unit without a BaseUnit, or the mapping names it).
UNIT_FACTORS = {"m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6},
                "N": {"N": 1.0, "kN": 1e3, "mN": 1e-3, "uN": 1e-6, "µN": 1e-6},
                "V": {"V": 1.0, "kV": 1e3, "mV": 1e-3}}
#: The SI base-unit exponents of the interface's units (an FMI BaseUnit: kg, m, s, A, ...)
DIMENSIONS = {"m": {"m": 1}, "N": {"kg": 1, "m": 1, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1}}
_PORT = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?\s*$")


def parse_port(text: str) -> tuple:
    """(name, unit or None) of a `ports` value: "In1", or "In1 [mm]" (the FMU's name and, for an FMU that
    declares no unit, the unit its value is in). ValueError for anything else."""
    m = _PORT.match(text) if isinstance(text, str) else None
    if m is None or not m.group("name") or (m.group("unit") is not None and not m.group("unit").strip()):
        raise ValueError(f"expected the FMU's variable name, optionally with its unit in brackets "
                         f"(\"In1\" or \"In1 [mm]\"), got {text!r}")
    unit = m.group("unit")
    return m.group("name"), unit.strip() if unit is not None else None


def _base_dims(base) -> dict:
    return {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(base, k)}


def unit_factor(unit: str, si: str, definitions) -> float:
    """The SI value of one `unit` of a quantity whose SI unit is `si` (m, N, V): from the FMU's UnitDefinition
    of that name when it has a BaseUnit (its factor; dimension and offset checked), else from UNIT_FACTORS.
    ValueError naming the unit when it is none of that quantity's."""
    for d in definitions or ():
        if d.name == unit and d.baseUnit is not None:
            if _base_dims(d.baseUnit) != DIMENSIONS[si]:
                raise ValueError(f"unit {unit!r} is defined in the FMU as {_base_dims(d.baseUnit)} in SI base units, "
                                 f"not as {si}")
            if d.baseUnit.offset:
                raise ValueError(f"unit {unit!r} has an offset ({d.baseUnit.offset:g}); only a factor is converted")
            return float(d.baseUnit.factor)
    factors = UNIT_FACTORS[si]
    if unit not in factors:
        raise ValueError(f"unit {unit!r} cannot be converted to {si!r} (known: {', '.join(factors)}; or define it "
                         f"in the FMU's UnitDefinitions with a BaseUnit)")
    return factors[unit]


def check_controller_interface(fmu: Path, ports: dict | None = None) -> dict:
    """The controller interface of `fmu` as {interface name: (the FMU's own name, its unit, the SI value of that
    unit)}; FmuError (every problem at once) unless it has the interface's names (or those `ports` maps them to),
    causality and type, and units that convert to the interface's SI ones. ports: interface name -> "Name" or
    "Name [unit]" (a scenario's `ports`, parse_port). A mapped variable must have a unit: the FMU's declared one,
    or the one the mapping names (both: they must agree); an unmapped variable without a unit is taken as SI."""
    md = read_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    ports = ports or {}
    problems, unmapped, found = [], False, {}
    for role, (causality, unit) in CONTROLLER_INTERFACE.items():
        name, said = parse_port(ports[role]) if role in ports else (role, None)
        label = repr(name) if name == role else f"{name!r} (the interface's {role})"
        v = variables.get(name)
        if v is None:
            problems.append(f"missing {causality} {label} [{unit}]")
            unmapped |= role not in ports
        elif v.causality != causality:
            problems.append(f"{label} is {v.causality}, must be {causality}")
        elif v.type not in REAL_TYPES:   # FMI 2.0 Real, FMI 3.0 Float64
            problems.append(f"{label} is {v.type}, must be Real")
        elif v.unit is not None and said is not None and v.unit != said:
            problems.append(f"{label} is declared in {v.unit!r}, the mapping says {said!r}")
        elif v.unit is None and said is None and role in ports:
            problems.append(f"{label} declares no unit: name it in the mapping, e.g. {role} = \"{name} [{unit}]\"")
        else:
            given = v.unit or said or unit
            try:
                found[role] = (name, given, unit_factor(given, unit, md.unitDefinitions))
            except ValueError as exc:
                problems.append(f"{label}: {exc}")
    if problems:
        hint = " (an FMU's own names are mapped with the scenario key ports, check-controller --ports)" if unmapped else ""
        raise FmuError(f"{fmu}: not a controller FMU with the usmforce interface: " + "; ".join(problems) + hint)
    return found


def component_specs(desc: SystemDescription, overrides: dict | None = None,
                    controller_fmu: Path | None = None, keep_bindings: bool = True,
                    origins: dict | None = None, roles: dict | None = None,
                    ports: dict | None = None) -> list[ComponentSpec]:
    """ComponentSpecs in SSD order; `controller_fmu` replaces the FMU of the component with the
    controller interface. `overrides` and `origins` are keyed by component name.

    origins: component -> {parameter: file} for overrides that came from a .ssv (named in errors);
    roles: the system's role -> component map (default: by interface, SystemDescription.roles);
    ports: the controller_fmu's own names of interface variables (check_controller_interface).
    """
    overrides = overrides or {}
    origins = origins or {}
    for comp in overrides:
        if comp not in desc.components:
            raise SspError(f"overrides name the unknown component {comp!r}; components: {', '.join(desc.components)}")
    inputs = {name: [] for name in desc.components}
    for a, ac, b, bc in desc.connections:
        inputs[b].append((bc, a, ac))
    controller = (roles or desc.roles())["controller"] if controller_fmu is not None else None
    specs, unknown = [], []          # unknown: (component, FMU, names it does not have, its parameters)
    for name, comp in desc.components.items():
        fmu = comp.source
        params = dict(comp.parameters)
        if name == controller:
            fmu = Path(controller_fmu)
            why = not_regular(fmu)
            if why is not None:
                raise FmuError(f"controller FMU {fmu}: {why}")
            interface = check_controller_interface(fmu, ports)
            if not keep_bindings:
                params = {}
        variables = model_variables(fmu)
        for pname, value in params.items():
            if pname not in variables:
                raise SspError(f"{desc.path}: a parameter binding of component {name!r} "
                               f"({comp.origins.get(pname, desc.path)}) sets {pname!r}, which {fmu.name} does not have")
        known = [n for n, var in variables.items() if var.causality == "parameter"]
        bad = [pname for pname in overrides.get(name, {}) if pname not in known]
        if bad:
            unknown.append((name, fmu, bad, known))
        params.update(overrides.get(name, {}))
        outputs = [c for c, (kind, _) in comp.connectors.items() if kind == "output"]
        own, scales = {}, {}    # the controller's connectors under the FMU's own names, in the FMU's own units
        if name == controller:
            own = {role: n for role, (n, _, _) in interface.items() if n != role}
            scales = {role: f for role, (_, _, f) in interface.items() if f != 1.0}
        for c in outputs + [i[0] for i in inputs[name]]:
            if own.get(c, c) not in variables:
                raise SspError(f"{desc.path}: connector {name}.{c} does not exist in {fmu.name}")
        specs.append(ComponentSpec(name, fmu, params, outputs, inputs[name], own, scales))
    if unknown:
        raise ScenarioError(_unknown_overrides(unknown, origins))
    return specs


def _unknown_overrides(unknown: list, origins: dict) -> str:
    """One message for every override that names a parameter its FMU does not have, each with its likely
    meaning (a single one keeps its FMU's whole parameter list)."""
    if len(unknown) == 1 and len(unknown[0][2]) == 1:
        name, fmu, (pname,), known = unknown[0]
        origin = origins.get(name, {}).get(pname)
        where = f" (set by {origin})" if origin else ""
        return f"override {name}.{pname}{where}: {fmu.name} has no parameter {pname!r}" + close_matches(pname, known)
    return "overrides name parameters the FMUs do not have: " + "; ".join(
        f"{name} ({fmu.name}): {unknown_names(bad, known)}" for name, fmu, bad, known in unknown)


# ---- FMPy's own SSP runner (fmpy.ssp.simulation.simulate_ssp) -------------------------------------
def fmpy_parameter_set(ssp: Path, variant: str | None = None, overrides: dict | None = None):
    """Every value the SSD's ParameterBindings set (then `overrides`), as one fmpy ParameterSet.

    fmpy 0.3.32's simulate_ssp applies no ParameterBinding of the SSD; it only sets the values of
    its `parameter_set` argument whose names are "<component>.<variable>". Pass this:
    simulate_ssp(ssp, ..., parameter_set=fmpy_parameter_set(ssp)). See docs/other-tools.md.
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = []
    with SspFolder(ssp) as folder:
        for spec in component_specs(folder.ssd(variant), overrides):
            types = {n: v.type for n, v in model_variables(spec.fmu).items()}
            params += [Parameter(name=f"{spec.name}.{n}", type=types[n], value=value)
                       for n, value in spec.parameters.items()]
    return ParameterSet(name="usmforce bindings", parameters=params)
