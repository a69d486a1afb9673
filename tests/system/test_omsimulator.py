"""OpenModelica's OMSimulator runs the project's SSPs as built; compared with the project's master in
Jacobi order (OMSimulator's only fixed-step master, "ma", is Jacobi-like: every FMU steps on the
inputs of the last exchange).

Runs when OMSIMULATOR_HOME names an OMSimulator installation (bin/OMSimulator, the C++ program;
lib/x86_64-linux-gnu/ with libOMSimulator.so and the Python package OMSimulator); skips without
it, fails under USMF_REQUIRE_OMSIMULATOR=1 (.ci/run sets both when it unpacked OMSimulator).
Both routes: the C++ program (`OMSimulator --stopTime=10 --resultFile=r.mat system.ssp`; the
pythonfmu FMUs with libpython preloaded) and the Python interface (`SSP(path).instantiate()`,
`initialize()`, `simulate()`), in a process of their own each.

OMSimulator's time grid: t_(k+1) = fl(t_k + h), the last step cut at the stop time
(SystemWC::doStep), each FMU stepped from t_k by fl(t_(k+1) - t_k) (ComponentFMUCS::stepUntil).
At h = 1 ms that grid drifts from the project's k*h by rounding (up to the bound derived in
`drift_bound`, about 1e-12 s after 10 s) and ends with a step of about 1e-13 s; the step sizes
are h, exactly, up to the last. The tests show that this is the whole difference: each
OMSimulator run equals, bit for bit, the Jacobi loop of the pure cores on OMSimulator's own grid,
and the project's master the same loop on k*h. The quantised measurements (x, f) equal the
master's in every row; the true signals differ in the last digits (the numbers in
docs/other-tools.md, checked here). At h = 2^-10 s both grids are exact and every signal equals
the master's bit for bit.
"""
from __future__ import annotations

import importlib
import math
import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from lxml import etree

from usmforce.controllers import LAWS
from usmforce.cosim.master import simulate
from usmforce.cosim.system import component_specs
from usmforce.plant import reference, stage
from usmforce.ssp import STEP, STOP, variant_file
from usmforce.ssp.read import SspFolder
from usmforce.ssp.write import ssd_tree
from conftest import ROOT, SSP_DIR
from test_libcosim import _jacobi_cores

H2 = 2.0 ** -10          # t_k = k h and t_k + h exact in binary: both grids exact
DEFAULT = "BCITSMC"      # SystemStructure.ssd's controller: the system OMSimulator opens in an .ssp
SYSTEMS = {"native": SSP_DIR / "native", "fmi3": SSP_DIR / "fmi3", "pythonfmu": SSP_DIR}
MEASURED = ("plant.x", "plant.f")
TRUE = ("reference.f_ref", "controller.u", "plant.x_true", "plant.v_true", "plant.f_true")
# the pythonfmu FMUs run their Python in the C++ program: 10 s take it about 13 s here
STOPS = {"native": STOP, "fmi3": STOP, "pythonfmu": 2.0}


@pytest.fixture(scope="session")
def oms() -> Path:
    home = os.environ.get("OMSIMULATOR_HOME")
    require = os.environ.get("USMF_REQUIRE_OMSIMULATOR") == "1"
    why = None
    if not home:
        why = "OMSIMULATOR_HOME is not set"
    elif not (Path(home) / "bin" / "OMSimulator").is_file() or not (_lib(Path(home)) / "OMSimulator").is_dir():
        why = f"OMSIMULATOR_HOME={home}: no bin/OMSimulator or lib/x86_64-linux-gnu/OMSimulator"
    if why is None:
        return Path(home)
    if require:
        pytest.fail(f"USMF_REQUIRE_OMSIMULATOR=1 but {why}")
    pytest.skip(f"{why} (an OMSimulator installation: .ci/run unpacks one)")


def _lib(home: Path) -> Path:
    return home / "lib" / "x86_64-linux-gnu"


def _libpython() -> Path:
    libdir, name = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    path = Path(libdir or "") / (name or "")
    if not path.is_file() or not path.name.endswith(".so") and ".so." not in path.name:
        pytest.skip(f"this Python ({sys.executable}) has no shared libpython: the C++ program needs one for "
                    "the pythonfmu FMUs")
    return path


def _python_home() -> str:
    return sys.base_prefix if sys.base_prefix == sys.base_exec_prefix else f"{sys.base_prefix}:{sys.base_exec_prefix}"


# ---- running OMSimulator --------------------------------------------------------------------------
_DRIVER = """
import sys
from OMSimulator import SSP
ssp, mat, stop, step = sys.argv[1:]
model = SSP(ssp).instantiate()          # the SSD's DefaultExperiment: stop time 10 s
model.setResultFile(mat)
if stop:
    model.setStopTime(float(stop))
if step:
    model.setFixedStepSize(float(step))  # the Python interface does not read the SSD's step
model.initialize()
model.simulate()
model.terminate()
model.delete()
"""


class Run:
    """An OMSimulator run: its log (stdout and stderr) and its result rows, one per time."""

    def __init__(self, log: str, mat: Path):
        self.log = log
        self.signals = _read_mat(mat)
        t = self.signals["time"]
        # OMSimulator writes a communication point twice (before and after the inputs are updated;
        # the outputs are the same in both): the last row of each time
        last = np.r_[np.diff(t) != 0, True]
        self.time = t[last]
        self.columns = {}
        for name, values in self.signals.items():
            key = re.sub(r"^.*\.(reference|controller|plant)\.", r"\1.", name)
            if key != name:
                self.columns[key] = values[last]
        first = np.r_[True, np.diff(t) != 0]
        self.outputs_twice_the_same = all(np.array_equal(self.signals[n][first][1:], self.signals[n][last][1:])
                                          for n in self.signals if _is_output(n))

    def column(self, name: str) -> np.ndarray:
        return self.columns[name]


def _is_output(name: str) -> bool:
    return any(name.endswith("." + o) for o in MEASURED + TRUE)


def _read_mat(path: Path) -> dict:
    """The signals of OMSimulator's result file (MATLAB v4, Dymola's layout: names, dataInfo, data_2)."""
    m = scipy.io.loadmat(str(path), chars_as_strings=False)
    names = ["".join(c).strip() for c in np.asarray(m["name"]).T]   # "binTrans": a name per column
    info, data = m["dataInfo"], m["data_2"]
    signals = [j for j in range(len(names)) if info[0, j] in (0, 2)]      # 1: the parameters (data_1)
    assert data.shape[0] == max(abs(int(info[1, j])) for j in signals)
    return {names[j]: np.sign(info[1, j]) * data[abs(info[1, j]) - 1] for j in signals}


def run_cpp(oms: Path, ssp: Path, stop: float, where: Path, pythonfmu: bool = False) -> Run:
    where.mkdir(parents=True, exist_ok=True)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(where)}   # OMSimulator saves a settings.json there
    if pythonfmu:  # a non-Python host: the FMUs' interpreter is this Python, loaded first
        env.update(LD_PRELOAD=str(_libpython()), PYTHONHOME=_python_home())   # no PYTHONPATH: none needed
    proc = subprocess.run([str(oms / "bin" / "OMSimulator"), f"--stopTime={stop!r}", "--resultFile=r.mat",
                           f"--tempDir={where}", str(ssp)], cwd=where, env=env, capture_output=True, text=True,
                          timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    return Run(log, where / "r.mat")


def run_python(oms: Path, ssp: Path, where: Path, stop: float | None = None, step: float | None = None) -> Run:
    where.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, LD_LIBRARY_PATH=str(_lib(oms)),
               PYTHONPATH=os.pathsep.join([str(_lib(oms))] + [p for p in sys.path if p]))
    proc = subprocess.run([sys.executable, "-c", _DRIVER, str(ssp), "r.mat", "" if stop is None else repr(stop),
                           "" if step is None else repr(step)], cwd=where, env=env, capture_output=True,
                          text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    return Run(log, where / "r.mat")


def archive(ssd: bytes, resources: Path, dest: Path) -> Path:
    """An .ssp of one SSD (as SystemStructure.ssd) and the FMUs and .ssv sets of `resources`."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for f in sorted(resources.iterdir()):
            if f.suffix in (".fmu", ".ssv"):
                zf.write(f, f"resources/{f.name}")
    return dest


def ssd_at(variant: str, step: float) -> bytes:
    """The generated SSD of `variant` with both masters' annotations at `step` (what write.py builds)."""
    law = importlib.import_module(LAWS[variant].__module__).VARIABLES
    tree = ssd_tree(variant, law, stage.VARIABLES, reference.VARIABLES, step=step)
    return etree.tostring(tree, pretty_print=True, xml_declaration=True, encoding="UTF-8")


# ---- the project's side -----------------------------------------------------------------------------
def master(system: Path, stop: float, step: float, variant: str | None = None):
    """The project's master in Jacobi order on the system's FMUs, and the components' parameters."""
    with SspFolder(system) as folder:
        specs = component_specs(folder.ssd(variant))
    return simulate(specs, stop, step, mode="jacobi"), {s.name: s.parameters for s in specs}


def oms_grid(stop: float, h: float) -> np.ndarray:
    """OMSimulator's communication points: t_(k+1) = fl(t_k + h), cut at the stop time."""
    t = [0.0]
    while t[-1] < stop:
        t.append(min(t[-1] + h, stop))
    return np.array(t)


def drift_bound(t: np.ndarray, h: float) -> np.ndarray:
    """|t_k - fl(k h)| <= sum_(j<=k) ulp(t_j)/2 + ulp(k h)/2: each addition t_(j-1) + h rounds to nearest
    (an error of at most half an ulp of its result), the product k h once (IEEE 754 double)."""
    half_ulps = np.array([math.ulp(x) / 2 for x in t])
    half_ulps[0] = 0.0
    return np.cumsum(half_ulps) + np.array([math.ulp(k * h) / 2 for k in range(len(t))])


def check_against_the_project(run: Run, system: Path, stop: float, law: str = DEFAULT) -> dict:
    """The checks of a run at the SSD's step (1 ms); returns the largest differences to the master."""
    assert run.outputs_twice_the_same
    t = oms_grid(stop, STEP)
    assert np.array_equal(run.time, t), "OMSimulator's times are not t += h"
    n = round(stop / STEP)
    ma, params = master(system, stop, STEP, law)
    k_h = np.arange(n + 1) * STEP
    assert np.array_equal(ma.time, k_h)
    drift = np.abs(t[:n + 1] - k_h)
    bound = drift_bound(t[:n + 1], STEP)
    assert np.all(drift <= bound) and len(t) <= n + 2
    if len(t) == n + 2:  # the last step, of the drift's length
        assert 0.0 < t[-1] - t[-2] <= bound[-1]
    # each run is exactly the Jacobi loop of the cores on its own grid (the step sizes fl(t_(k+1) - t_k))
    cores = _jacobi_cores(law, params, t, np.diff(t))
    for j, name in enumerate(ma.names[1:], start=1):
        assert np.array_equal(run.column(name), cores[:, j]), name
    assert np.array_equal(ma.data, _jacobi_cores(law, params, k_h, np.full(n, STEP)))
    # the measurements (quantised) equal the master's in every row; the true signals differ in the last digits
    for name in MEASURED:
        assert np.array_equal(run.column(name)[:n + 1], ma.column(name)), name
    return {name: float(np.max(np.abs(run.column(name)[:n + 1] - ma.column(name)))) for name in TRUE} | {
        "drift": float(drift.max()), "drift bound": float(bound.max()), "last step": float(t[-1] - t[-2]),
        "rows": len(t)}


def assert_clean(run: Run, fmi3: bool = False) -> None:
    lines = run.log.splitlines()
    assert not [ln for ln in lines if ln.startswith(("error", "warning"))], run.log[-3000:]
    loop = "Alg. loop" in run.log
    if not fmi3:
        assert not loop, run.log[-3000:]
    else:
        # OMSimulator 3.0's FMI 3.0 reader looks for <InitialUnknowns> (FMI 2.0's name) in the
        # ModelStructure, never reads an FMI 3.0 <InitialUnknown> and takes every output to depend on
        # every input at start-up: a start-up loop (KINSOL) that the FMUs do not have (their
        # InitialUnknowns declare it: test_fmi3_initial_unknowns_break_the_loop). When this assertion
        # fails, OMSimulator reads them: make it `not loop` as for FMI 2.0.
        assert loop, "OMSimulator reads FMI 3.0 InitialUnknowns now: no start-up loop, as for FMI 2.0"


# ---- the tests ----------------------------------------------------------------------------------------
_measured: dict = {}


@pytest.mark.parametrize("flavour", sorted(SYSTEMS))
def test_the_cpp_program_runs_each_shipped_ssp_as_built(oms, flavour, tmp_path):
    system = SYSTEMS[flavour]
    run = run_cpp(oms, system / "usmforce.ssp", STOPS[flavour], tmp_path, pythonfmu=flavour == "pythonfmu")
    assert_clean(run, fmi3=flavour == "fmi3")
    found = check_against_the_project(run, system, STOPS[flavour])
    assert found["rows"] == round(STOPS[flavour] / STEP) + 2   # the drift leaves a last step of ~1e-13 s


@pytest.mark.parametrize("flavour", sorted(SYSTEMS))
def test_the_python_interface_runs_each_shipped_ssp_as_built(oms, flavour, tmp_path):
    """SSP(path).instantiate(): the stop time from the SSD (10 s), OMSimulator's default step (1 ms)."""
    system = SYSTEMS[flavour]
    run = run_python(oms, system / "usmforce.ssp", tmp_path)
    assert_clean(run, fmi3=flavour == "fmi3")
    assert run.time[-1] == STOP
    check_against_the_project(run, system, STOP)


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_variant_at_2_minus_10_s_equals_the_jacobi_master_bit_for_bit(oms, law, tmp_path):
    """Each controller's SSD as write.py generates it, at the step 2^-10 s (its annotations say so,
    the C++ program takes the step from there), native FMUs: every signal of every row."""
    system = SYSTEMS["native"]
    assert ssd_at(law, STEP) == (system / variant_file(law)).read_bytes()   # as shipped, at 1 ms
    ssp = archive(ssd_at(law, H2), system / "resources", tmp_path / "usmforce.ssp")
    run = run_cpp(oms, ssp, STOP, tmp_path / "run")
    assert_clean(run)
    ma, _ = master(system, STOP, H2, law)
    assert np.array_equal(run.time, ma.time)
    for name in ma.names[1:]:
        assert np.array_equal(run.column(name), ma.column(name)), name


@pytest.mark.parametrize("flavour", sorted(SYSTEMS))
def test_both_routes_at_2_minus_10_s_equal_the_jacobi_master_bit_for_bit(oms, flavour, tmp_path):
    system, stop = SYSTEMS[flavour], STOPS[flavour]
    assert ssd_at(DEFAULT, STEP) == (system / "SystemStructure.ssd").read_bytes()
    ssp = archive(ssd_at(DEFAULT, H2), system / "resources", tmp_path / "usmforce.ssp")
    runs = [run_cpp(oms, ssp, stop, tmp_path / "cpp", pythonfmu=flavour == "pythonfmu"),
            run_python(oms, system / "usmforce.ssp", tmp_path / "py", stop=stop, step=H2)]
    ma, _ = master(system, stop, H2)
    for run in runs:
        assert_clean(run, fmi3=flavour == "fmi3")
        assert np.array_equal(run.time, ma.time)
        for name in ma.names[1:]:
            assert np.array_equal(run.column(name), ma.column(name)), name


def test_a_parameter_set_bound_in_the_ssd_is_applied(oms, tmp_path):
    """The plant bound to membrane_3layer.ssv instead of plant_nominal.ssv (a stiffer membrane, its own
    rest position): OMSimulator's run equals the master's on the same SSD, and not the nominal run."""
    system = SYSTEMS["native"]
    nominal = '<ssd:ParameterBinding source="resources/plant_nominal.ssv"/>'
    ssd = ssd_at(DEFAULT, H2).decode()
    assert ssd.count(nominal) == 1
    folder = tmp_path / "three"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(ssd.replace(nominal, nominal.replace("plant_nominal",
                                                                                      "membrane_3layer")))
    os.symlink(system / "resources", folder / "resources")
    run = run_cpp(oms, archive((folder / "SystemStructure.ssd").read_bytes(), system / "resources",
                               tmp_path / "three.ssp"), 3.0, tmp_path / "run")
    assert_clean(run)
    three, params = master(folder, 3.0, H2)
    one, nominal_params = master(system, 3.0, H2)
    assert params["plant"]["k_e"] != nominal_params["plant"]["k_e"]
    for name in three.names[1:]:
        assert np.array_equal(run.column(name), three.column(name)), name
    assert not np.array_equal(three.column("plant.f_true"), one.column("plant.f_true"))


def test_fmi3_initial_unknowns_break_the_loop():
    """What OMSimulator 3.0 does not read: the FMI 3.0 FMUs declare the start-up dependencies (the
    controller's u on nothing, the plant's and reference's outputs on their parameters only, no
    input), so no importer that reads them sees a start-up loop; and the controller's output has no
    dependency list (depends on every known) that OMSimulator would misread."""
    from fmpy import read_model_description
    for name in ("USMPlant", "ForceReference", DEFAULT):
        md = read_model_description(str(SSP_DIR / "fmi3" / "resources" / f"{name}.fmu"))
        for u in md.initialUnknowns:
            assert u.dependencies is not None and all(d.causality == "parameter" for d in u.dependencies), name
            if name == DEFAULT:
                assert u.dependencies == []
        for u in md.outputs:
            assert (u.dependencies is None) == (name == DEFAULT), name


def test_the_numbers_in_docs_other_tools_are_the_measured_ones(oms, tmp_path):
    """docs/other-tools.md's OMSimulator table: the largest differences of a 10 s native run (the C++
    program, BCITSMC, 1 ms) to the project's Jacobi master, as measured here."""
    system = SYSTEMS["native"]
    found = check_against_the_project(run_cpp(oms, system / "usmforce.ssp", STOP, tmp_path), system, STOP)
    units = {"reference.f_ref": "N", "controller.u": "V", "plant.x_true": "m", "plant.v_true": "m/s",
             "plant.f_true": "N"}
    table = "\n".join([f"| `{n}` | {found[n]:.2g} {units[n]} |" for n in TRUE]
                      + [f"| time: largest drift from k h | {found['drift']:.2g} s (bound {found['drift bound']:.2g} s) |",
                         f"| time: the last step | {found['last step']:.2g} s |"])
    doc = "\n".join(line.strip() for line in (ROOT / "docs" / "other-tools.md").read_text().splitlines())
    assert table in doc, f"docs/other-tools.md: the OMSimulator table is not the measured one:\n{table}"
