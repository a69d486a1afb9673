"""`usmforce new-controller NAME`: a working controller from a template in a few minutes.

In a source checkout: writes controller_fmu/<name>.py (the law, registered by naming convention),
its C99 core controller_fmu/c/<name>.c and <name>.h (the native flavour's law, registered by the same
convention: usmforce.builder.native_sources.specs takes every law whose <name>.[ch] are there; its
<NAME>_check and <NAME>_params.h are generated from the Python law's validator and table) and
tests/unit/test_law_<name>.py, from usmforce/tools/templates/ (law.py.tmpl, law.c.tmpl, law.h.tmpl,
test_law.py.tmpl: the same force PI loop in Python and in C, bit for bit). After `usmforce build`
the new controller has its FMUs (fmus/NAME.fmu, fmus/native/NAME.fmu, fmus/fmi3/NAME.fmu), its SSP
variant (ssp/NAME.ssd) and a place in every suite run with `variant = "*"`;
`usmforce check-controller fmus/NAME.fmu` judges it, and the law-level differential tests
(tests/native/test_native_laws.py) compare its C core with its Python law.

From an installed wheel (or with `standalone`): writes a standalone project into a folder (the
current one): <name>.py, a plain pythonfmu controller with no usmforce code inside (the force PI
of docs/own-controller.md), and test_<name>.py, which builds it and runs check-controller.
"""
from __future__ import annotations

import keyword
import re
from pathlib import Path

from usmforce import paths
from usmforce.errors import UsmforceError

TEMPLATES = Path(__file__).resolve().parent / "templates"


class TemplateError(UsmforceError, ValueError):
    """A controller name the template cannot take, or a file it would overwrite."""


# FMU and SSD names the build already uses (usmforce.builder.pythonfmu_flavour.specs, usmforce.ssp.variant_file)
_RESERVED = {"usmplant", "forcereference", "systemstructure"}


def check_name(name: str) -> str:
    """The module name of a new controller called `name` (TemplateError for a name it cannot take)."""
    if not re.fullmatch(r"[A-Z][A-Za-z0-9]*", name) or keyword.iskeyword(name):
        raise TemplateError(f"controller name {name!r}: use a capitalised identifier such as 'MYPI' "
                            "(it becomes the FMU's model name and the law's class name)")
    if name.casefold() in _RESERVED:
        raise TemplateError(f"controller name {name!r} is taken: fmus/{name}.fmu or ssp/{name}.ssd would overwrite "
                            "the plant, the reference or the default system structure")
    module = name.lower()
    if module in ("common", "slaves"):
        raise TemplateError(f"controller name {name!r} clashes with controller_fmu/{module}.py")
    return module


def _write(pairs) -> list[Path]:
    for path, _ in pairs:
        if path.exists():
            raise TemplateError(f"{path} exists already; choose another name or edit it")
    for path, text in pairs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return [path for path, _ in pairs]


def c_core(name: str) -> tuple[str, str]:
    """The C99 core of the template's law called `name`: (<name>.c, <name>.h), the twin of law.py.tmpl's."""
    from usmforce.builder.native_sources import fill
    values = {"NAME": name, "MODULE": check_name(name)}
    return (fill((TEMPLATES / "law.c.tmpl").read_text(), values), fill((TEMPLATES / "law.h.tmpl").read_text(), values))


def new_controller(name: str, root: Path | None = None) -> list[Path]:
    """Write controller_fmu/<name>.py, its C core controller_fmu/c/<name>.c and .h and
    tests/unit/test_law_<name>.py into a source checkout (default: this one); nothing if any of them exists."""
    if root is None:
        if paths.CHECKOUT is None:
            raise TemplateError("new-controller adds a law to a source checkout; from an installed wheel use "
                                "new_standalone (the command line does)")
        root = paths.CHECKOUT
    root = Path(root)
    module = check_name(name)
    law = root / "controller_fmu" / f"{module}.py"
    cdir = root / "controller_fmu" / "c"
    test = root / "tests" / "unit" / f"test_law_{module}.py"
    c_source, c_header = c_core(name)
    return _write([(law, (TEMPLATES / "law.py.tmpl").read_text().format(name=name)),
                   (cdir / f"{module}.c", c_source), (cdir / f"{module}.h", c_header),
                   (test, (TEMPLATES / "test_law.py.tmpl").read_text().format(name=name, module=module))])


def standalone_source(name: str) -> str:
    """The plain pythonfmu controller called `name` (the code docs/own-controller.md shows for ForcePI)."""
    return (TEMPLATES / "standalone.py.tmpl").read_text().format(name=name, module=check_name(name))


def new_standalone(name: str, dest: Path) -> list[Path]:
    """Write <name>.py (a plain pythonfmu controller) and test_<name>.py (builds it, runs check-controller) into dest."""
    module = check_name(name)
    dest = Path(dest)
    return _write([(dest / f"{module}.py", standalone_source(name)),
                   (dest / f"test_{module}.py",
                    (TEMPLATES / "standalone_test.py.tmpl").read_text().format(name=name, module=module))])
