"""A law made by `usmforce new-controller` has a C core that compiles and equals its Python law, bit for bit.

In a temporary copy of what a new law needs of the checkout (controller_fmu/c/common.[ch], empty
controller_fmu/ and tests/unit/ folders) `new_controller("ZZPI", root=...)` writes the law from the
templates (usmforce/tools/templates/law.py.tmpl, law.c.tmpl, law.h.tmpl, test_law.py.tmpl); the Python law
is imported as usmforce.controllers.zzpi from there (not registered in LAWS: the checkout is not changed),
then
- its C core goes through every law-level differential test of tests/native/test_native_laws.py that a
  registered law goes through (the same test functions: random excitation and random parameters with every
  internal signal of its state, the closed loop, the parameter messages, the refused step, the state copy),
  with the signals found from its C state as for any registered law;
- its native FMUs (FMI 2.0 and 3.0, built by usmforce.builder.native.build_one from the same spec the build
  makes of a registered law, native_sources.law_spec) runs the closed loop with the Python plant and reference and
  gives the Python law's u, bit for bit, at every step.
"""
from __future__ import annotations

import importlib.util
import shutil
import struct
import sys

import pytest

import test_native_laws as laws_tests
from usmforce.builder import native_sources
from usmforce.plant.reference import ForceReference
from usmforce.plant.stage import USMStage
from usmforce.tools.newcontroller import new_controller

NAME = "ZZPI"


@pytest.fixture(scope="module")
def new_law(tmp_path_factory):
    """The template's law ZZPI in a temporary checkout copy: (its Python module, its C folder)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found on PATH: the template's C law cannot be compiled")
    root = tmp_path_factory.mktemp("new_law")
    cdir = root / "controller_fmu" / "c"
    cdir.mkdir(parents=True)
    (root / "tests" / "unit").mkdir(parents=True)
    for f in ("common.c", "common.h"):
        shutil.copyfile(native_sources.controller_dir() / f, cdir / f)
    written = new_controller(NAME, root=root)
    assert [p.relative_to(root).as_posix() for p in written] == [
        "controller_fmu/zzpi.py", "controller_fmu/c/zzpi.c", "controller_fmu/c/zzpi.h", "tests/unit/test_law_zzpi.py"]
    assert native_sources.has_core(NAME, cdir)
    modname = f"usmforce.controllers.{NAME.lower()}"
    spec = importlib.util.spec_from_file_location(modname, root / "controller_fmu" / f"{NAME.lower()}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module   # its relative imports are the package's (common, runtime.interface)
    try:
        spec.loader.exec_module(module)
        yield module, cdir
    finally:
        sys.modules.pop(modname, None)


@pytest.fixture(scope="module")
def core(new_law):
    module, cdir = new_law
    laws_tests.CORES[NAME] = laws_tests.Core(NAME, module, cdir)
    try:
        yield laws_tests.CORES[NAME]
    finally:
        laws_tests.CORES.pop(NAME, None)
        laws_tests._SIGNALS.pop(NAME, None)


@pytest.fixture(scope="module")
def lib(core, tmp_path_factory):
    return laws_tests.build_lib(tmp_path_factory.mktemp("new_law_lib"), [NAME])


def test_the_template_writes_a_c_core_the_native_build_registers(core):
    """The C core's files are the law's by the build's naming convention; its state's fields are the Python
    law's attributes (I, u), so the law-level differential tests compare them."""
    assert laws_tests.signal_names(NAME) == ("I", "u")
    text = (core.c_dir / "zzpi.c").read_text()
    assert "ZZPI_step" in text and "@" not in text and "{name}" not in text


@pytest.mark.parametrize("check", ["test_random_excitation", "test_random_parameters", "test_closed_loop_scurve",
                                   "test_parameter_messages", "test_state_copy"])
def test_the_c_core_passes_the_law_level_differential_tests(lib, check):
    getattr(laws_tests, check)(lib, NAME)


def test_a_refused_step_leaves_the_c_state_unchanged(lib):
    import math
    law = laws_tests.CLaw(lib, NAME)
    law.step(1e-3, 1e-6, 0.05, 0.1)
    before = law.state.raw
    for h in (0.0, -1e-3, math.inf, math.nan):
        rc, u = law.step_rc(h, 1e-6, 0.05, 0.1)
        assert rc == laws_tests.USM_BAD_STEP and math.isnan(u) and law.state.raw == before


@pytest.mark.parametrize("version", ["2", "3"])
def test_the_native_fmu_of_the_new_law_equals_the_python_law(core, tmp_path, version):
    """The FMU the build makes of the new law (FMI 2.0 and 3.0, this machine's platform) in the closed loop
    with the Python plant and the 0.5 Hz S-curve: u equals the Python law's bit for bit at every step, 2 s."""
    from usmforce.builder.native import VERSIONS, build_one
    from usmforce.fmi.fmu import FmuInstance
    spec = native_sources.law_spec(NAME, core.module, core.c_dir)
    fmi = VERSIONS[version]
    fmu = build_one(spec, tmp_path / "fmus", fmi, stamp="2026-01-01T00:00:00Z", targets=fmi.platforms()[:1])
    h, ref = 1e-3, ForceReference({})
    plant_fmu, plant_py = USMStage({}), USMStage({})
    py_law = core.law({})
    with FmuInstance(fmu, "new_law") as inst:
        inst.set({})
        inst.initialize(0.0)
        assert inst.get(["u"]) == [0.0]
        for k in range(2000):
            t = k * h
            r = ref.value(t)
            inst.set_inputs(["x", "f", "f_ref"], [plant_fmu.x_meas, plant_fmu.f_meas, r])
            inst.do_step(t, h)
            u_fmu = inst.get(["u"])[0]
            u_py = py_law.step(h, plant_py.x_meas, plant_py.f_meas, r)
            if struct.pack("<d", u_fmu) != struct.pack("<d", u_py):
                pytest.fail(f"{NAME} FMU: step {k}: u = {u_fmu!r}, Python u = {u_py!r}")
            plant_fmu.step(t, h, u_fmu)
            plant_py.step(t, h, u_py)
    assert abs(plant_py.f_true - ref.value(2.0)) < 0.05   # the loop tracks (not a diverged run)
