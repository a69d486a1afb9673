"""The SSP system: generated from the FMUs' variable tables, read back for the master.

Layout written by `usmforce build` (SSP 1.0):

    ssp/SystemStructure.ssd      default variant: BCITSMC
    ssp/<LAW>.ssd                one variant per other registered controller
    ssp/resources/*.ssv          parameter sets: plant_nominal, membrane_<n>layer, <LAW>_gains
                                 (the tables' values: tuned gains), <LAW>_design (pre-tuning)
    ssp/resources/*.fmu          copies of fmus/*.fmu (not committed)
    ssp/usmforce.ssp             the archive of all of the above

Each SSD wires reference -> controller -> plant: reference.f_ref -> controller.f_ref,
plant.x -> controller.x, plant.f -> controller.f, controller.u -> plant.u. Every FMU input and
output is a connector with its ssc:Real unit; the noise-free plant outputs are connectors too
(unconnected), so that a master records them. Each component has one parameter binding (libcosim
applies only the first binding of a component): the plant binds plant_nominal.ssv (every plant
parameter, one membrane layer), the controller its <LAW>_gains.ssv; the membrane_<n>layer.ssv
sets are overlays for scenarios (`parameter_sets`). A libcosim fixed-step annotation
(1 ms) sits in the default experiment, an OpenModelica one (OMSimulator's fixed-step master, the
same step) at the end of the system; each tool ignores the other's.
"""
from __future__ import annotations

from usmforce.errors import UsmforceError

DEFAULT_VARIANT = "BCITSMC"
STEP = 1e-3  # s, the paper's sampling time (dSPACE DS1104, section V)
STOP = 10.0  # s, default experiment

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    # OMSimulator's annotation schema (its oms.xsd); OMSimulator matches the prefix "oms:" literally
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
CONNECTIONS = (
    ("reference", "f_ref", "controller", "f_ref"),
    ("plant", "x", "controller", "x"),
    ("plant", "f", "controller", "f"),
    ("controller", "u", "plant", "u"),
)


#: The roles of a system's components, found by their interface (SSD connectors), not their names:
#: role -> (input connectors, output connectors) a component must have.
ROLES = {
    "plant": (("u",), ("x", "f", "x_true", "v_true", "f_true")),
    "controller": (("x", "f", "f_ref"), ("u",)),
    "reference": ((), ("f_ref",)),
}


class SspError(UsmforceError, ValueError):
    """An SSD/SSV/SSP file is invalid or inconsistent; the message names the file and the element."""


def interface_text(role: str) -> str:
    ins, outs = ROLES[role]
    return "; ".join(p for p in (f"inputs {', '.join(ins)}" if ins else "", f"outputs {', '.join(outs)}") if p)


def has_role(connectors: dict, role: str) -> bool:
    """Whether a component with these connectors (name -> kind "input"/"output") has a role's interface."""
    ins, outs = ROLES[role]
    return all(connectors.get(n) == "input" for n in ins) and all(connectors.get(n) == "output" for n in outs)


def find_roles(connectors: dict, where, explicit: dict | None = None) -> dict:
    """role -> component name, for components given as name -> {connector: kind}: each role is the
    one component with its interface (ROLES), or the component `explicit` names for it (a scenario's
    `roles` table). SspError naming the role, its interface and the candidates otherwise."""
    explicit = explicit or {}
    out = {}
    for role in ROLES:
        if role in explicit:
            name = explicit[role]
            if name not in connectors:
                raise SspError(f"{where}: roles.{role} = {name!r}: no such component; components: "
                               f"{', '.join(connectors)}")
            if not has_role(connectors[name], role):
                raise SspError(f"{where}: roles.{role} = {name!r}: the component lacks the {role} interface "
                               f"({interface_text(role)})")
            out[role] = name
            continue
        found = [n for n, conns in connectors.items() if has_role(conns, role)]
        if len(found) != 1:
            what = "no component has" if not found else f"{len(found)} components ({', '.join(found)}) have"
            raise SspError(f"{where}: {what} the {role} interface ({interface_text(role)}); name the {role} in the "
                           f"scenario: roles = {{ {role} = \"<component>\" }}")
        out[role] = found[0]
    return out


def qname(prefix: str, tag: str) -> str:
    """The Clark name {namespace}tag of an SSP element."""
    return f"{{{NS[prefix]}}}{tag}"


def variant_file(variant: str) -> str:
    """The SSD file of a controller variant: SystemStructure.ssd for the default one."""
    return "SystemStructure.ssd" if variant == DEFAULT_VARIANT else f"{variant}.ssd"
