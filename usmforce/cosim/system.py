"""From an SSP (archive or folder) and a choice of variant/controller to the master's components.

Parameter values come from the SSD's bindings (.ssv files and inline sets, in order), then from
the caller's overrides. Every name is checked against the FMU's modelDescription, so a .ssv or a
scenario that sets a variable the FMU does not have is an error that names both (an override: a
ScenarioError with the close matches and the FMU's parameters).
"""
from __future__ import annotations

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


def check_controller_interface(fmu: Path, ports: dict | None = None) -> None:
    """Raise FmuError unless `fmu` has the controller interface (names, causality, units); ports: the FMU's own
    names of interface variables (a scenario's `ports`), the others keep theirs. The values cross as they are: a
    variable in other units than the interface's SI ones (mm, mN, ...) is refused, not converted."""
    variables = model_variables(fmu)
    ports = ports or {}
    problems, unmapped = [], False
    for role, (causality, unit) in CONTROLLER_INTERFACE.items():
        name = ports.get(role, role)
        label = repr(name) if name == role else f"{name!r} (the interface's {role})"
        v = variables.get(name)
        if v is None:
            problems.append(f"missing {causality} {label} [{unit}]")
            unmapped |= role not in ports
        elif v.causality != causality:
            problems.append(f"{label} is {v.causality}, must be {causality}")
        elif v.type not in REAL_TYPES:   # FMI 2.0 Real, FMI 3.0 Float64
            problems.append(f"{label} is {v.type}, must be Real")
        elif v.unit not in (None, unit):
            problems.append(f"{label} has unit {v.unit!r}, must be {unit!r} (values are not converted: export the "
                            f"FMU with SI units)")
    if problems:
        hint = " (an FMU's own names are mapped with the scenario key ports, check-controller --ports)" if unmapped else ""
        raise FmuError(f"{fmu}: not a controller FMU with the usmforce interface: " + "; ".join(problems) + hint)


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
            check_controller_interface(fmu, ports)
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
        own = dict(ports or {}) if name == controller else {}   # the connectors under the FMU's own names
        for c in outputs + [i[0] for i in inputs[name]]:
            if own.get(c, c) not in variables:
                raise SspError(f"{desc.path}: connector {name}.{c} does not exist in {fmu.name}")
        specs.append(ComponentSpec(name, fmu, params, outputs, inputs[name], own))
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
