"""Inspecting built FMUs: validation (fmpy) and interface listing."""
from __future__ import annotations

from pathlib import Path

from .build import FMU_DIR


def problems(fmu: Path) -> list[str]:
    """fmpy's validation problems of one FMU (empty list: valid)."""
    from fmpy.validation import validate_fmu
    return list(validate_fmu(str(fmu)))


def validate_all(fmus: list[Path] | None = None) -> int:
    fmus = fmus or sorted(FMU_DIR.glob("*.fmu"))
    if not fmus:
        print(f"no FMUs found in {FMU_DIR}; run `usmforce build` first")
        return 1
    bad = 0
    for fmu in fmus:
        if not fmu.is_file():
            print(f"{fmu}: no such file")
            bad += 1
            continue
        found = problems(fmu)
        print(f"{fmu.name}: {'OK' if not found else f'{len(found)} problem(s)'}")
        for msg in found:
            print(f"  - {msg}")
        bad += bool(found)
    return 1 if bad else 0
