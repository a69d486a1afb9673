"""The one-way rule of the layout (docs/architecture.md), checked on the sources' imports.

- The FMU side (fmu_runtime/, plant_fmu/, controller_fmu/) is what ships inside the FMUs: the
  runtime imports only the standard library and pythonfmu; the plant and controller packages
  import only the standard library and the runtime; all of it by relative imports only, so that
  the build can copy the folders into an FMU byte for byte.
- The host side (usmforce/) is layered: a module imports only from its own layer or lower ones
  (table LAYERS), never a private (underscore) name of another module, and there is no import
  cycle between modules.
- Tests use the public API: no test imports a private name of the package.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

from conftest import ROOT

FMU_SIDE = {"fmu_runtime": "runtime", "plant_fmu": "plant", "controller_fmu": "controllers"}

#: Host layers, lowest first: a module may import from its own layer and the ones before it.
LAYERS = [
    ["usmforce.runtime"],
    ["usmforce.plant", "usmforce.controllers"],
    ["usmforce.version", "usmforce.errors", "usmforce.paths", "usmforce.files", "usmforce.progress"],
    ["usmforce.builder"],
    ["usmforce.fmi"],
    ["usmforce.ssp"],
    ["usmforce.cosim"],
    ["usmforce.reports"],
    ["usmforce.experiments"],
    ["usmforce.batch"],
    ["usmforce.studies"],
    ["usmforce.tuning"],
    ["usmforce.tools"],
    ["usmforce.api", "usmforce.cli", "usmforce"],
]


def _layer(module: str) -> int:
    best = None
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".")) and (best is None or len(n) > len(best[1])):
                best = (i, n)
    assert best is not None, f"{module} is in no layer of LAYERS"
    return best[0]


def _stdlib(name: str) -> bool:
    return name.split(".")[0] in sys.stdlib_module_names or name == "__future__"


def _imports(path: Path):
    """(line, module imported or None, level, names) of every import statement of a file."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, 0, []
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module, node.level, [a.name for a in node.names]


def _host_modules():
    for path in sorted((ROOT / "usmforce").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield path, ".".join(parts)


def test_fmu_side_imports_only_the_standard_library_pythonfmu_and_the_runtime():
    bad = []
    for folder, package in FMU_SIDE.items():
        for path in sorted((ROOT / folder).glob("*.py")):
            for line, mod, level, names in _imports(path):
                where = f"{path.relative_to(ROOT)}:{line}"
                if level == 0:
                    ok = _stdlib(mod) or (package == "runtime" and mod.split(".")[0] == "pythonfmu")
                    if not ok:
                        bad.append(f"{where}: absolute import of {mod!r} (the FMU side imports only the standard "
                                   "library" + (", pythonfmu" if package == "runtime" else "") + " and, by relative "
                                   "imports, the runtime)")
                elif level == 1:
                    continue  # its own package
                elif level == 2 and package != "runtime":
                    target = (mod or "").split(".")[0] if mod else names[0]
                    if target != "runtime":
                        bad.append(f"{where}: imports '..{mod or names[0]}': only '..runtime' is allowed")
                else:
                    bad.append(f"{where}: relative import leaving the FMU side (level {level})")
    assert not bad, "\n".join(bad)


def test_host_modules_import_only_their_own_or_lower_layers_and_no_private_names():
    bad = []
    for path, module in _host_modules():
        mine = _layer(module)
        for line, mod, level, names in _imports(path):
            where = f"{path.relative_to(ROOT)}:{line}"
            if level:
                bad.append(f"{where}: relative import (the host side uses absolute imports)")
                continue
            if mod is None or not (mod == "usmforce" or mod.startswith("usmforce.")):
                continue
            targets = [mod] if names == [] else [f"{mod}.{n}" if f"{mod}.{n}" in _ALL_MODULES else mod for n in names]
            for target in targets:
                if _layer(target) > mine and not module.startswith(_layer_name(target)):
                    bad.append(f"{where}: {module} (layer {mine}) imports {target} (layer {_layer(target)}), a higher layer")
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{where}: imports the private name {n!r} from {mod}")
    assert not bad, "\n".join(bad)


def _layer_name(module: str) -> str:
    return LAYERS[_layer(module)][0]


_ALL_MODULES = {m for _, m in _host_modules()}


def test_no_import_cycle_between_host_modules():
    graph = {m: set() for m in _ALL_MODULES}
    for path, module in _host_modules():
        for _, mod, level, names in _imports(path):
            if level or mod is None or not mod.startswith("usmforce"):
                continue
            for n in names or [None]:
                target = f"{mod}.{n}" if n and f"{mod}.{n}" in _ALL_MODULES else mod
                if target in graph and target != module and not module.startswith(target + ".") \
                        and target != "usmforce":
                    graph[module].add(target)
    # the package's __init__ re-exports the API (it imports api, which imports the rest): not an edge back
    graph.pop("usmforce", None)
    seen, stack, cycles = set(), [], []

    def visit(m):
        if m in stack:
            cycles.append(" -> ".join(stack[stack.index(m):] + [m]))
            return
        if m in seen:
            return
        seen.add(m)
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            visit(t)
        stack.pop()
    for m in sorted(graph):
        visit(m)
    assert not cycles, "\n".join(cycles)


def test_tests_use_no_private_name_of_the_package():
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for line, mod, level, names in _imports(path):
            if mod and mod.startswith("usmforce"):
                bad += [f"{path.relative_to(ROOT)}:{line}: {mod}.{n}" for n in names
                        if n.startswith("_") and not n.startswith("__")]
    assert not bad, "\n".join(bad)


def test_the_build_layer_needs_no_pythonfmu_for_the_native_flavour():
    """usmforce.builder's native flavour (its C, its modelDescription of either FMI version) imports neither
    pythonfmu nor the slaves that subclass it: it reads the variable tables and the slaves' declarations
    from source. Only the pythonfmu flavour (pythonfmu_flavour.build) calls pythonfmu, when it builds."""
    import subprocess
    code = ("import sys\n"
            "from usmforce.builder import native, versions\n"
            "for s in native.specs():\n"
            "    for v in versions.VERSIONS.values():\n"
            "        v.describe(s.interface(), ['x.c'], '2000-01-01T00:00:00Z')\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'pythonfmu' or m.endswith('.slaves'))\n"
            "assert not bad, bad\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    bad = [f"{path.relative_to(ROOT)}:{line} imports {mod}" for path, module in _host_modules()
           if module.startswith("usmforce.builder.") and module != "usmforce.builder.pythonfmu_flavour"
           for line, mod, _, _ in _imports(path) if mod and mod.split(".")[0] == "pythonfmu"]
    assert not bad, "\n".join(bad)
