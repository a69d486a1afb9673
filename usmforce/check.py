"""`usmforce check-controller FILE.fmu`: is this FMU a usable force controller for this plant?

Works on any FMU, also one this project did not build. Static checks first (zip, FMI 2.0
co-simulation, a binary for this platform, fmpy's validation, the controller interface of
DESIGN.md: inputs x [m], f [N], f_ref [N], output u [V]); then the FMU replaces the controller
in the standard closed loop (scenarios/check/standard.toml) and the run is judged:

| check        | passes when                                                                      |
|--------------|----------------------------------------------------------------------------------|
| runs         | the co-simulation completes (no FMI error, no non-finite value, no divergence)    |
| stable       | e_max over the window < 0.5 amplitude (50 mN) and the force never leaves [0, 1 N] |
| limits       | |u| <= 10 V at every step (the M-663 driver's +/-10 V command range)              |
| tracking     | e_rms over the window (measured force) is reported beside the paper's BCITSMC     |

Verdict PASS if every check passes, else FAIL with the reasons.
"""
from __future__ import annotations

import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmu import FmuError
from .scenario import SCENARIO_DIR, load

STANDARD = SCENARIO_DIR / "check" / "standard.toml"
U_LIMIT = 10.0          # V, PI M-663 analog driver command range (+/-10 V, docs/parameter-sources.md)
E_MAX_STABLE = 0.05     # N, half the S-curve amplitude: beyond it the loop is not tracking
F_CEILING = 1.0         # N, ten times the reference peak: a force beyond it is a runaway


@dataclass
class Report:
    fmu: Path
    checks: list = field(default_factory=list)   # (name, ok, detail)
    metrics: dict | None = None

    @property
    def ok(self) -> bool:
        return all(ok for _, ok, _ in self.checks)

    def add(self, name, ok, detail):
        self.checks.append((name, bool(ok), detail))
        return ok

    def text(self) -> str:
        lines = [f"check-controller {self.fmu}"]
        for name, ok, detail in self.checks:
            lines.append(f"  [{'ok' if ok else 'FAIL'}] {name}: {detail}")
        failed = [n for n, ok, _ in self.checks if not ok]
        lines.append("verdict: PASS" if not failed else f"verdict: FAIL ({', '.join(failed)})")
        return "\n".join(lines)


def static_checks(fmu: Path, rep: Report) -> bool:
    from fmpy import read_model_description
    from .fmutools import problems
    from .system import check_controller_interface
    if not rep.add("file", fmu.is_file() and zipfile.is_zipfile(fmu),
                   "a zip archive" if fmu.is_file() and zipfile.is_zipfile(fmu) else "missing or not a zip archive"):
        return False
    try:
        md = read_model_description(str(fmu))
    except Exception as exc:
        rep.add("modelDescription", False, f"unreadable: {exc}")
        return False
    if not rep.add("FMI 2.0 co-simulation", md.fmiVersion == "2.0" and md.coSimulation is not None,
                   f"fmiVersion {md.fmiVersion}, co-simulation {'yes' if md.coSimulation else 'no'}"):
        return False
    ident = md.coSimulation.modelIdentifier
    from fmpy import platform, sharedLibraryExtension  # the platform folder FMPy loads from
    binary = f"binaries/{platform}/{ident}{sharedLibraryExtension}"
    with zipfile.ZipFile(fmu) as zf:
        has_binary = binary in zf.namelist()
    if not rep.add("binary", has_binary, binary + (" present" if has_binary else " missing: cannot run on this platform")):
        return False
    found = problems(fmu)
    rep.add("fmpy validate", not found, "no problems" if not found else "; ".join(found[:5]))
    try:
        check_controller_interface(fmu)
        rep.add("interface", True, "inputs x [m], f [N], f_ref [N]; output u [V]")
    except FmuError as exc:
        rep.add("interface", False, str(exc).split(": ", 1)[-1])
        return False
    return True


def closed_loop(fmu: Path, rep: Report, scenario: Path = STANDARD) -> None:
    from .run import RunError, run_scenario
    sc = load(scenario)
    sc.controller_fmu = fmu.resolve()
    sc.name = f"check_{fmu.stem}"
    out = Path(tempfile.mkdtemp(prefix="usmforce_check_"))
    try:
        try:
            o = run_scenario(sc, out)
        except RunError as exc:
            rep.add("runs", False, str(exc))
            return
        rep.add("runs", True, f"{sc.stop_time:g} s completed ({sc.stop_time / o.wall:.0f}x real time)")
        from .run import read_csv
        names, data = read_csv(o.folder / "timeseries.csv")
        f_true = data[:, names.index("plant.f_true")]
        u = data[:, names.index("controller.u")]
        m = o.metrics["measured"]
        rep.metrics = o.metrics
        rep.add("stable", m["e_max"] < E_MAX_STABLE and f_true.max() <= F_CEILING,
                f"e_max {m['e_max']:.4f} N (limit {E_MAX_STABLE} N), peak force {f_true.max():.3f} N")
        over = int(np.count_nonzero(np.abs(u) > U_LIMIT + 1e-12))
        rep.add("limits", over == 0, f"max |u| {np.abs(u).max():.2f} V, {over} steps beyond {U_LIMIT:g} V")
        rep.add("tracking", True, f"e_rms {m['e_rms']:.4f} N, e_max {m['e_max']:.4f} N on the measured force "
                                  f"(paper's BCITSMC at 0.5 Hz: 0.0016 / 0.0045 N)")
    finally:
        shutil.rmtree(out, ignore_errors=True)


def check_controller(fmu: Path, scenario: Path = STANDARD) -> Report:
    fmu = Path(fmu)
    rep = Report(fmu)
    if static_checks(fmu, rep):
        closed_loop(fmu, rep, scenario)
    return rep
