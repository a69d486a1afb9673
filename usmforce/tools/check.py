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
|              | (info: not judged)                                                               |
| robustness   | no case of the screen ends in a limit cycle, a divergence or an FMU error          |
|              | (verdicts of usmforce.studies.robust; "degraded" is reported, not failed)                |

One line per case: e_rms, e_max, the saturated fraction of the window and of the last 2 s, the
verdict. Then one line per check: [ok], [warn] (passed; a note says what a host loses, e.g. an
FMU without units), [info] (reported, not judged) or [FAIL] with a `fix:` line (FIXES).
Verdict PASS if no check failed, else FAIL with the reasons (naming the cases).
A JSON report (`--json FILE`) holds every check and case.
"""
from __future__ import annotations

import json
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from usmforce.fmi.fmu import FmuError, binary_path, read_description
from usmforce import paths


U_LIMIT = 10.0          # V, PI M-663 analog driver command range (+/-10 V, docs/parameter-sources.md)
E_MAX_STABLE = 0.05     # N, half the S-curve amplitude: beyond it the loop is not tracking
F_CEILING = 1.0         # N, ten times the reference peak: a force beyond it is a runaway


#: What to do when a check fails (printed under it, and in the JSON report as "fix").
FIXES = {
    "file": "an FMU is a zip archive (modelDescription.xml, binaries/, resources/): export it again from your tool, "
            "or build a pythonfmu one with `python -m pythonfmu build -f Controller.py`",
    "modelDescription": "the archive needs a well-formed modelDescription.xml at its root: export the FMU again",
    "FMI co-simulation": "export the FMU for FMI 2.0 or 3.0 Co-Simulation (not Model Exchange, not FMI 1.0)",
    "binary": "build or export the FMU for this platform; an FMU that ships sources/ can be compiled for it "
              "(fmpy.util.compile_platform_binary)",
    "fmpy validate": "correct the modelDescription as the message says (`usmforce info FILE` lists the variables)",
    "interface": "declare Real inputs x, f, f_ref and a Real output u, in m, N, N and V (or with no units); an FMU "
                 "with other names: map them with --ports x=In1 f=In2 f_ref=In3 u=Out1 (the scenario key `ports`)",
    "runs": "the standard loop stopped early: the message above names the FMI call and the FMU's own reason; "
            "`usmforce run check/standard --set controller_fmu=FILE -v` shows the FMU's log",
    "stable": "the loop does not follow the reference: raise the integral action or the gain, then check again",
    "limits": "clip u to +/-10 V inside the FMU (the M-663 driver's command range)",
    "robustness": "docs/own-controller.md, 'When a case fails', says for each named case which margin is missing",
    "parameter set": "give the path of an existing .ssv file",
}

#: fmpy's InitialUnknowns finding for an output without `initial` (pythonfmu 0.7's default): its fix.
INITIAL_UNKNOWNS_FIX = ("an output without an `initial` attribute (pythonfmu's default) must be listed in "
                        "ModelStructure/InitialUnknowns, which pythonfmu 0.7 does not write: declare the output "
                        "`Real(\"u\", causality=Fmi2Causality.output, initial=Fmi2Initial.exact)` (its start value is "
                        "the attribute's value before the first step, e.g. self.u = 0.0; docs/own-controller.md)")


@dataclass
class Report:
    fmu: Path
    checks: list = field(default_factory=list)   # (name, status "ok" | "warn" | "info" | "FAIL", detail, fix)
    metrics: dict | None = None
    cases: list = field(default_factory=list)    # usmforce.studies.robust cells of the screen

    def as_json(self) -> dict:
        return {"fmu": str(self.fmu), "verdict": "PASS" if self.ok else "FAIL",
                "checks": [{"name": n, "ok": st != "FAIL", "status": st, "detail": d, "fix": fix}
                           for n, st, d, fix in self.checks],
                "cases": self.cases, "metrics": self.metrics}

    @property
    def ok(self) -> bool:
        return all(st != "FAIL" for _, st, _, _ in self.checks)

    def add(self, name, ok, detail, fix=None, passed="ok"):
        """Record a check: failed (with what to do: `fix`, FIXES by default) or passed as `passed`:
        "ok", "warn" (passed, with a note on what a host loses) or "info" (reported, not judged)."""
        status = passed if ok else "FAIL"
        self.checks.append((name, status, detail, None if status == "ok" else fix or FIXES.get(name)))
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
        for name, status, detail, fix in self.checks:
            lines.append(f"  [{status}] {name}: {detail}")
            if fix:
                lines.append(f"         {'fix' if status == 'FAIL' else 'note'}: {fix}")
        failed = [n for n, st, _, _ in self.checks if st == "FAIL"]
        lines.append("verdict: PASS" if not failed else f"verdict: FAIL ({', '.join(failed)})")
        return "\n".join(lines)


def static_checks(fmu: Path, rep: Report, ports: dict | None = None) -> bool:
    from usmforce.fmi.tools import problems
    from usmforce.cosim.system import CONTROLLER_INTERFACE, check_controller_interface, model_variables
    if not rep.add("file", fmu.is_file() and zipfile.is_zipfile(fmu),
                   "a zip archive" if fmu.is_file() and zipfile.is_zipfile(fmu) else "not a zip archive"):
        return False
    try:
        md = read_description(fmu)
    except FmuError as exc:
        rep.add("modelDescription", False, str(exc).split(": ", 1)[-1])
        return False
    fmi3 = md.fmiVersion.startswith("3.")
    if not rep.add("FMI co-simulation", (md.fmiVersion == "2.0" or fmi3) and md.coSimulation is not None,
                   f"fmiVersion {md.fmiVersion}, co-simulation {'yes' if md.coSimulation else 'no'}"):
        return False
    binary = binary_path(md)
    with zipfile.ZipFile(fmu) as zf:
        has_binary = binary in zf.namelist()
    if not rep.add("binary", has_binary, binary + (" present" if has_binary else " missing: cannot run on this platform")):
        return False
    found = problems(fmu)
    rep.add("fmpy validate", not found, "no problems" if not found else "; ".join(found[:5]),
            fix=INITIAL_UNKNOWNS_FIX if any("InitialUnknowns" in p for p in found) else None)
    ports = ports or {}
    try:
        interface = check_controller_interface(fmu, ports)
    except FmuError as exc:
        rep.add("interface", False, str(exc).split(": ", 1)[-1])
        return False
    if ports or any(f != 1.0 for _, _, f in interface.values()):
        rep.add("ports", True, ", ".join(
            f"{role} = {name} [{unit}]" + ("" if f == 1.0 else f" (x {f:g} -> {CONTROLLER_INTERFACE[role][1]})")
            for role, (name, unit, f) in interface.items()) + " (the FMU's own names and units; the scenario key "
            "`ports`)", passed="info")
    variables = model_variables(fmu)
    declared = {role: variables[name].unit or (unit if role in ports else None)
                for role, (name, unit, _) in interface.items()}
    names = "inputs x, f, f_ref; output u"
    missing = [n for n in CONTROLLER_INTERFACE if declared[n] is None]
    if not missing:
        rep.add("interface", True, "inputs x, f, f_ref; output u: names, causality, type and units checked"
                + ("" if all(f == 1.0 for _, _, f in interface.values()) else " (converted to m, N, V)"))
    else:
        rep.add("interface", True, f"{names}: names, causality and type checked; no unit declared for "
                                   f"{', '.join(missing)} (assumed {', '.join(CONTROLLER_INTERFACE[n][1] for n in missing)})",
                fix="a host that checks or converts units (SSP connectors, OMSimulator, Simulink) cannot do so for "
                    "these variables and would wire, say, x in mm without a word; declare the units if your tool "
                    "can (pythonfmu 0.7 cannot)", passed="warn")
    return True


def closed_loop(fmu: Path, rep: Report, scenario: Path | None = None, parameter_set: Path | None = None,
                full: bool = False, workers=None, echo=None, flavour: str | None = "auto",
                ports: dict | None = None) -> None:
    from usmforce.studies.robust import build_sweep, cells, load_cases
    from usmforce.batch.runner import run_sweep
    cases = load_cases()
    picked = cases.cases if full else cases.pick(cases.screen if "nominal" in cases.screen
                                                 else ("nominal",) + cases.screen)
    over = {"controller_fmu": str(fmu.resolve()), **({"ports": dict(ports)} if ports else {})}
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
                                  f"the measured force (paper's BCITSMC at 0.5 Hz: 0.0016 / 0.0045 N)", passed="info")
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
                     workers=None, flavour: str | None = "auto", ports: dict | None = None) -> Report:
    """The report on a controller FMU (FMI 2.0 or 3.0); the plant and reference of the loop are the `flavour`'s
    FMUs ("auto": the native ones when built; the same numbers either way); ports: the FMU's own names of the
    interface variables (the scenario key `ports`)."""
    fmu = Path(fmu)
    rep = Report(fmu)
    if parameter_set is not None and not Path(parameter_set).is_file():
        rep.add("parameter set", False, f"{parameter_set}: no such .ssv file")
        return rep
    if static_checks(fmu, rep, ports):
        closed_loop(fmu, rep, scenario, parameter_set, full, workers, flavour=flavour, ports=ports)
    return rep
