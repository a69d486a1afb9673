"""`usmforce init`: a copy of the shipped scenario files in the current folder, to edit."""
from __future__ import annotations

import shutil
from pathlib import Path

from usmforce import paths
from usmforce.errors import UsmforceError


def copy_scenarios(dest: Path, force: bool = False) -> tuple[list[Path], list[Path]]:
    """Copy every shipped scenario file (TOML, .ssv, .json) into dest; (written, kept as they were)."""
    src = paths.shipped_scenarios()
    dest = Path(dest)
    if dest.resolve() == src.resolve():
        raise UsmforceError(f"{dest} is the shipped scenarios folder itself (a source checkout has its scenarios "
                            "already)")
    written, kept = [], []
    for f in sorted(src.rglob("*")):
        if not f.is_file() or f.suffix not in (".toml", ".ssv", ".json"):
            continue
        target = dest / f.relative_to(src)
        if target.exists() and not force:
            kept.append(target)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(f, target)
        written.append(target)
    return written, kept
