"""`usmforce check-controller FILE.fmu`: will this FMU work as the force controller of this plant,
in this project's master and in other tools?

Works on any FMU, also one this project did not build. Static checks first (zip, FMI 2.0
co-simulation, a binary for this platform, fmpy's validation, the controller interface: inputs
x [m], f [N], f_ref [N], output u [V]); then the FMU replaces the controller in the standard
closed loop (scenarios/check/standard.toml, 6 s of the paper's 0.5 Hz S-curve) and in a short
robustness screen taken from the robustness suite (scenarios/robust/cases.toml, its `screen`
list: one extra sample of command delay, every connection at 0 at the first exchange, a sensor
dropout sample, motor gain x0.5 and x2), every case in both master orders (Gauss-Seidel and
Jacobi, which libcosim and most other hosts use). `--full` runs every case of the suite instead.

| check        | passes when                                                                      |
|--------------|----------------------------------------------------------------------------------|
| runs         | the standard loop completes (no FMI error, no non-finite value, no divergence)    |
| stable       | e_max over the window < 0.5 amplitude (50 mN) and the force never leaves [0, 1 N] |
| limits       | |u| <= 10 V at every step (the M-663 driver's +/-10 V command range)              |
| tracking     | e_rms over the window (measured force) is reported beside the paper's BCITSMC     |
| robustness   | no case of the screen ends in a limit cycle, a divergence or an FMU error          |
|              | (verdicts of usmforce.studies.robust; "degraded" is reported, not failed)                |

One line per case: e_rms, e_max, the saturated fraction of the window and of the last 2 s, the
verdict. Verdict PASS if every check passes, else FAIL with the reasons (naming the cases).
A JSON report (`--json FILE`) holds every check and case.
"""
from __future__ import annotations

import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from usmforce.fmi.fmu import FmuError, read_description
from usmforce import paths


U_LIMIT = 10.0          # V, PI M-663 analog driver command range (+/-10 V, docs/parameter-sources.md)
E_MAX_STABLE = 0.05     # N, half the S-curve amplitude: beyond it the loop is not tracking
F_CEILING = 1.0         # N, ten times the reference peak: a force beyond it is a runaway


@dataclass
class Report:
    fmu: Path
    checks: list = field(default_factory=list)   # (name, ok, detail)
    metrics: dict | None = None
    cases: list = field(default_factory=list)    # usmforce.studies.robust cells of the screen

    def as_json(self) -> dict:
        return {"fmu": str(self.fmu), "verdict": "PASS" if self.ok else "FAIL",
                "checks": [{"name": n, "ok": ok, "detail": d} for n, ok, d in self.checks],
                "cases": self.cases, "metrics": self.metrics}

    @property
    def ok(self) -> bool:
        return all(ok for _, ok, _ in self.checks)

    def add(self, name, ok, detail):
        self.checks.append((name, bool(ok), detail))
        return ok

    def text(self) -> str:
        lines = [f"check-controller {self.fmu}"]
        if self.cases:
            lines.append("  case                  order          e_rms [mN]  e_max [mN]  sat window  sat last 2 s  verdict")
            for c in self.cases:
                if c.get("e_rms") is None:
                    lines.append(f"  {c['case']:<21} {c['mode']:<14} {'-':>10}  {'-':>10}  {'-':>10}  {'-':>12}  "
                                 f"{c['verdict']}: {' '.join(str(c.get('error')).split())[:120]}")
                    continue
                lines.append(f"  {c['case']:<21} {c['mode']:<14} {c['e_rms'] * 1e3:>10.3g}  {c['e_max'] * 1e3:>10.3g}  "
                             f"{c['sat_fraction']:>10.1%}  {c['sat_fraction_tail']:>12.1%}  {c['verdict']}")
        for name, ok, detail in self.checks:
            lines.append(f"  [{'ok' if ok else 'FAIL'}] {name}: {detail}")
        failed = [n for n, ok, _ in self.checks if not ok]
        lines.append("verdict: PASS" if not failed else f"verdict: FAIL ({', '.join(failed)})")
        return "\n".join(lines)


def static_checks(fmu: Path, rep: Report) -> bool:
    from usmforce.fmi.tools import problems
    from usmforce.cosim.system import check_controller_interface
    if not rep.add("file", fmu.is_file() and zipfile.is_zipfile(fmu),
                   "a zip archive" if fmu.is_file() and zipfile.is_zipfile(fmu) else "missing or not a zip archive"):
        return False
    try:
        md = read_description(fmu)
    except FmuError as exc:
        rep.add("modelDescription", False, str(exc).split(": ", 1)[-1])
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


def closed_loop(fmu: Path, rep: Report, scenario: Path | None = None, parameter_set: Path | None = None,
                full: bool = False, workers=None, echo=None, flavour: str | None = "auto") -> None:
    from usmforce.studies.robust import build_sweep, cells, load_cases
    from usmforce.batch.runner import run_sweep
    cases = load_cases()
    picked = cases.cases if full else cases.pick(cases.screen if "nominal" in cases.screen
                                                 else ("nominal",) + cases.screen)
    over = {"controller_fmu": str(fmu.resolve())}
    if parameter_set is not None:
        over["parameter_sets"] = {"controller": [str(Path(parameter_set).resolve())]}
    label = fmu.stem
    scenario = paths.shipped_scenarios() / "check" / "standard.toml" if scenario is None else Path(scenario)
    sweep = build_sweep(cases, [(label, over)], picked, base=scenario, flavour=flavour)
    out = Path(tempfile.mkdtemp(prefix="usmforce_check_"))
    try:
        run_sweep(sweep, out, workers=workers, echo=echo or (lambda *a: None), plots=False)
        found = {(c["case"], c["mode"]): c for c in cells(sweep, out)}
        nominal = found.get(("nominal", "gauss-seidel"))
        rep.cases = [found[(r.params["case"], r.params["mode"])] for r in sweep.runs
                     if (r.params["case"], r.params["mode"]) in found]
        if nominal is None or nominal.get("e_rms") is None:
            rep.add("runs", False, (nominal or {}).get("error") or "the standard loop did not run")
            return
        m = json.loads((out / "runs" / nominal["id"] / "metrics.json").read_text())
        rep.metrics = m
        rep.add("runs", True, f"{m['stop_time']:g} s completed ({m['real_time_factor']:.0f}x real time)")
        peak = m["limits"]["f_true_peak"]
        rep.add("stable", m["measured"]["e_max"] < E_MAX_STABLE and peak <= F_CEILING,
                f"e_max {m['measured']['e_max']:.4f} N (limit {E_MAX_STABLE} N), peak force {peak:.3f} N")
        over_limit = m["effort"]["u_max"] > U_LIMIT + 1e-12
        rep.add("limits", not over_limit, f"max |u| {m['effort']['u_max']:.2f} V (limit {U_LIMIT:g} V)")
        rep.add("tracking", True, f"e_rms {m['measured']['e_rms']:.4f} N, e_max {m['measured']['e_max']:.4f} N on "
                                  f"the measured force (paper's BCITSMC at 0.5 Hz: 0.0016 / 0.0045 N)")
        bad = [f"{c['case']} ({c['mode']}): {c['verdict']}" for c in rep.cases
               if c["verdict"] in ("limit cycle", "diverged", "FMU error")]
        degraded = [f"{c['case']} ({c['mode']})" for c in rep.cases if c["verdict"] == "degraded"]
        detail = (f"{len(rep.cases)} cases, both orders: " + ("no limit cycle, divergence or FMU error" if not bad
                                                             else "; ".join(bad)))
        if degraded:
            detail += f"; degraded: {', '.join(degraded)}"
        rep.add("robustness", not bad, detail)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def check_controller(fmu: Path, scenario: Path | None = None, parameter_set: Path | None = None, full: bool = False,
                     workers=None, flavour: str | None = "auto") -> Report:
    """The report on a controller FMU; the plant and reference of the loop are the `flavour`'s FMUs
    ("auto": the native ones when built; the same numbers either way)."""
    fmu = Path(fmu)
    rep = Report(fmu)
    if parameter_set is not None and not Path(parameter_set).is_file():
        rep.add("parameter set", False, f"{parameter_set}: no such .ssv file")
        return rep
    if static_checks(fmu, rep):
        closed_loop(fmu, rep, scenario, parameter_set, full, workers, flavour=flavour)
    return rep
