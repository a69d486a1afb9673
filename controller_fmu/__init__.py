"""Force controllers (pure Python cores, one module per law) and their registry.

A law is registered by naming convention: every module of this package (other than `common`
and `slaves`) that defines `NAME` and a class of that name is a law. The class has
`step(h, x, f, f_ref) -> u`; the module has `PARAMETERS`, `VARIABLES` (inputs x, f, f_ref;
output u; parameters) and `validate(params)`. `usmforce new-controller NAME` writes such a
module from the template. `LAWS` (name -> class) drives the build (one FMU per law), the SSP
variants (one .ssd per law) and every suite run with `variant = "*"`; adding a module is all it
takes. See docs/controllers.md and docs/own-controller.md.
"""
import importlib
import pkgutil

_NOT_LAWS = {"common", "slaves"}


def _discover() -> dict:
    laws = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name in _NOT_LAWS or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        name = getattr(module, "NAME", None)
        if name is not None:
            laws[name] = getattr(module, name)
    return laws


LAWS = _discover()
