"""`usmforce new-controller NAME`: a working controller from the template in a few minutes.

Writes controller_fmu/<name>.py (the law, registered by naming convention) and
tests/unit/test_law_<name>.py from usmforce/templates/. After `usmforce build` the new
controller has its FMU (fmus/NAME.fmu), its SSP variant (ssp/NAME.ssd) and a place in every
suite run with `variant = "*"`; `usmforce check-controller fmus/NAME.fmu` judges it.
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


# FMU and SSD names the build already uses (usmforce.tools.build.specs, usmforce.ssp.variant_file)
_RESERVED = {"usmplant", "forcereference", "systemstructure"}


def new_controller(name: str, root: Path | None = None) -> list[Path]:
    """Write controller_fmu/<name>.py and tests/unit/test_law_<name>.py into a source checkout (default: this one)."""
    if root is None:
        if paths.CHECKOUT is None:
            raise TemplateError("new-controller adds a law to the source tree (controller_fmu/): run it in a checkout of "
                                "usmforce (git clone, then `make build`), not from an installed wheel")
        root = paths.CHECKOUT
    root = Path(root)
    if not re.fullmatch(r"[A-Z][A-Za-z0-9]*", name) or keyword.iskeyword(name):
        raise TemplateError(f"controller name {name!r}: use a capitalised identifier such as 'MYPI' "
                            "(it becomes the FMU's model name and the law's class name)")
    if name.casefold() in _RESERVED:
        raise TemplateError(f"controller name {name!r} is taken: fmus/{name}.fmu or ssp/{name}.ssd would overwrite "
                            "the plant, the reference or the default system structure")
    module = name.lower()
    if module in ("common", "slaves"):
        raise TemplateError(f"controller name {name!r} clashes with controller_fmu/{module}.py")
    law = root / "controller_fmu" / f"{module}.py"
    test = root / "tests" / "unit" / f"test_law_{module}.py"
    for path in (law, test):
        if path.exists():
            raise TemplateError(f"{path} exists already; choose another name or edit it")
    law.write_text((TEMPLATES / "law.py.tmpl").read_text().format(name=name))
    test.write_text((TEMPLATES / "test_law.py.tmpl").read_text().format(name=name, module=module))
    return [law, test]
