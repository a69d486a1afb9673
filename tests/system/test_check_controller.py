"""`usmforce check-controller` on controller FMUs built outside the project (plain pythonfmu)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from conftest import ROOT


TEMPLATE = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    """A plain force PI controller written without usmforce."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = self.f = self.f_ref = self.{out} = 0.0
        self.Kp, self.Ki, self.integral = {kp}, {ki}, 0.0
        for name in ("x", "f", "f_ref"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.register_variable(Real("{out}", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        for name in ("Kp", "Ki"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def do_step(self, t, h):
        e = self.f_ref - self.f
        self.integral += e * h
        self.{out} = max(-10.0, min(10.0, self.Kp * e + self.Ki * self.integral))
        return True
'''


def build_foreign(tmp_path: Path, name: str, kp: float, ki: float, out: str = "u") -> Path:
    src = tmp_path / f"{name}.py"
    src.write_text(TEMPLATE.format(name=name, kp=kp, ki=ki, out=out))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(src), "-d", str(tmp_path)],
                   check=True, capture_output=True, cwd=tmp_path)
    return tmp_path / f"{name}.fmu"


def check(fmu: Path):
    return subprocess.run([sys.executable, "-m", "usmforce.cli", "check-controller", str(fmu)],
                          capture_output=True, text=True, cwd=ROOT)


def docs_controller() -> str:
    """The plain pythonfmu controller docs/own-controller.md shows (its python block with the class)."""
    text = (ROOT / "docs" / "own-controller.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    found = [b for b in blocks if "class ForcePI(Fmi2Slave)" in b]
    assert len(found) == 1, "docs/own-controller.md shows the ForcePI controller once"
    return found[0]


def build_source(tmp_path: Path, source: str, module: str = "force_pi") -> Path:
    (tmp_path / f"{module}.py").write_text(source)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", f"{module}.py", "-d", str(tmp_path)],
                   check=True, capture_output=True, cwd=tmp_path)
    return tmp_path / "ForcePI.fmu"


def test_the_plain_pythonfmu_controller_of_the_docs_passes_with_a_units_warning(tmp_path):
    from usmforce.tools.newcontroller import standalone_source
    code = docs_controller()
    assert code == standalone_source("ForcePI"), "the docs show what `new-controller --standalone` writes"
    p = check(build_source(tmp_path, code))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "[ok] fmpy validate: no problems" in p.stdout and "[ok] stable" in p.stdout
    # pythonfmu 0.7 declares no units: reported as not checked, never as [ok]
    assert "[ok] interface" not in p.stdout
    assert "[warn] interface: inputs x, f, f_ref; output u: names, causality and type checked; no unit declared " \
           "for x, f, f_ref, u (assumed m, N, N, V)" in p.stdout
    assert "note: a host that checks or converts units" in p.stdout
    assert "[info] tracking" in p.stdout
    assert "[ok] robustness: 12 cases, both orders: no limit cycle" in p.stdout
    assert p.stdout.rstrip().endswith("verdict: PASS")


def test_an_output_without_initial_exact_fails_validation_with_the_fix_named(tmp_path):
    code = docs_controller().replace(", initial=Fmi2Initial.exact", "")
    assert "initial=Fmi2Initial" not in code
    p = subprocess.run([sys.executable, "-m", "usmforce.cli", "check-controller", str(build_source(tmp_path, code)),
                        "--json", str(tmp_path / "r.json")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1
    assert "[FAIL] fmpy validate: ModelStructure/InitialUnknowns" in p.stdout
    assert 'fix: an output without an `initial` attribute' in p.stdout
    assert 'Real("u", causality=Fmi2Causality.output, initial=Fmi2Initial.exact)' in p.stdout
    import json
    doc = json.loads((tmp_path / "r.json").read_text())
    row, = [c for c in doc["checks"] if c["name"] == "fmpy validate"]
    assert row["status"] == "FAIL" and "Fmi2Initial.exact" in row["fix"]


def test_wrong_interface_fails_with_the_reason(tmp_path):
    p = check(build_foreign(tmp_path, "ForeignPIwrong", 20.0, 2000.0, out="voltage"))
    assert p.returncode == 1
    assert "[FAIL] interface:" in p.stdout and "missing output 'u' [V]" in p.stdout
    assert "fix: declare Real inputs x, f, f_ref and a Real output u" in p.stdout
    assert "verdict: FAIL (interface)" in p.stdout


def test_detuned_controller_fails_the_stability_check(tmp_path):
    # integral action far too weak: the force lags the S-curve by tens of mN
    p = check(build_foreign(tmp_path, "ForeignPIweak", 0.5, 5.0))
    assert p.returncode == 1
    assert "[FAIL] stable" in p.stdout


def test_not_an_fmu(tmp_path):
    bad = tmp_path / "Bad.fmu"
    bad.write_text("not a zip")
    p = check(bad)
    assert p.returncode == 1 and "[FAIL] file: not a zip archive" in p.stdout


def test_a_missing_file_is_a_usage_error_not_a_failed_check(tmp_path, capsys):
    from usmforce.cli import main
    assert main(["check-controller", str(tmp_path / "nosuch.fmu")]) == 2
    assert capsys.readouterr().err.strip().endswith("nosuch.fmu: no such file")
    assert main(["check-controller", str(tmp_path)]) == 2
    assert "is a folder, not a file" in capsys.readouterr().err


def test_a_controller_stable_only_in_gauss_seidel_fails_with_the_jacobi_case_named(tmp_path):
    """Issue 17: the nominal-tuned FPI gains track in the project's Gauss-Seidel master but lock
    into a +/-10 V limit cycle in a Jacobi master (libcosim, most hosts): the check says so."""
    report = tmp_path / "report.json"
    p = subprocess.run([sys.executable, "-m", "usmforce.cli", "check-controller", str(ROOT / "fmus" / "FPI.fmu"),
                        "--parameter-set", str(ROOT / "scenarios" / "tuned" / "nominal" / "FPI.ssv"),
                        "--json", str(report)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1, p.stdout + p.stderr
    lines = {tuple(line.split()[:2]): line for line in p.stdout.splitlines() if line.startswith("  ") and "%" in line}
    assert lines[("nominal", "gauss-seidel")].endswith("stable")
    assert lines[("nominal", "jacobi")].endswith("limit cycle")
    assert "[FAIL] robustness:" in p.stdout and "nominal (jacobi): limit cycle" in p.stdout
    assert "[ok] stable" in p.stdout  # the Gauss-Seidel loop alone would have passed it
    import json
    doc = json.loads(report.read_text())
    assert doc["verdict"] == "FAIL"
    by = {(c["case"], c["mode"]): c for c in doc["cases"]}
    assert by[("nominal", "jacobi")]["sat_fraction_tail"] > 0.5 and by[("nominal", "gauss-seidel")]["sat_fraction"] == 0.0
    # the screen: every listed case in both orders
    from usmforce.studies.robust import load_cases
    screen = load_cases().screen
    assert {c for c, _ in by} == {"nominal", *screen} and {o for _, o in by} == {"gauss-seidel", "jacobi"}


def test_a_missing_parameter_set_is_named(tmp_path):
    p = subprocess.run([sys.executable, "-m", "usmforce.cli", "check-controller", str(ROOT / "fmus" / "FPI.fmu"),
                        "--parameter-set", str(tmp_path / "nope.ssv")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1 and f"[FAIL] parameter set: {tmp_path / 'nope.ssv'}: no such .ssv file" in p.stdout
