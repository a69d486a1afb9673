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

from .scenario import ROOT

TEMPLATES = Path(__file__).resolve().parent / "templates"


class TemplateError(ValueError):
    pass


# FMU and SSD names the build already uses (usmforce.build.specs, usmforce.ssp.variant_file)
_RESERVED = {"usmplant", "forcereference", "systemstructure"}


def new_controller(name: str, root: Path = ROOT) -> list[Path]:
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
