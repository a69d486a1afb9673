"""Shared test helpers: paths of the built FMUs and a single-FMU stepping loop."""
from __future__ import annotations

import fcntl
import math
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from usmforce.fmi.fmu import FmuInstance

# The tests run in the checkout (make test): its built FMUs, SSP folder and .ssp archive.
ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:   # the checkout's benchmarks/ (the libcosim route): not a package of the wheel
    sys.path.append(str(ROOT))
FMU_DIR = ROOT / "fmus"
SSP_DIR = ROOT / "ssp"
SSP_ARCHIVE = SSP_DIR / "usmforce.ssp"
SCENARIO_DIR = ROOT / "scenarios"


# What a new machine has of the user's home folder: nothing. The test session runs with HOME and the XDG
# folders in an empty folder of its own (made by the xdist controller; its workers inherit the environment), so
# that no test reads what an earlier run left in the home folder (a Wine prefix, the compiled loop's cache,
# pip's cache) and none writes there; tests/unit/test_test_session.py checks it. The compiled stepping loop is
# built into that empty cache once, as `usmforce build` does for a user.
HOME_VARIABLES = ("HOME", "XDG_CACHE_HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_STATE_HOME")
SESSION_HOME_MARK = "USMF_TEST_SESSION_HOME"


def pytest_configure(config):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    home = Path(tempfile.mkdtemp(prefix="usmforce-test-home-"))
    config.stash[_HOME_KEY] = home
    os.environ.update({"HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache"),
                       "XDG_CONFIG_HOME": str(home / ".config"), "XDG_DATA_HOME": str(home / ".local" / "share"),
                       "XDG_STATE_HOME": str(home / ".local" / "state"), SESSION_HOME_MARK: str(home)})
    for name in ("WINEPREFIX", "MPLCONFIGDIR", "PIP_CACHE_DIR"):
        os.environ.pop(name, None)
    from usmforce.cosim import native_loop
    if native_loop.compiler():
        native_loop.build_library()


def pytest_unconfigure(config):
    home = config.stash.get(_HOME_KEY, None)
    if home is not None:
        shutil.rmtree(home, ignore_errors=True)


_HOME_KEY = pytest.StashKey[Path]()


SLOW_TIERS = ("system", "faults", "ux", "packaging")


def pytest_collection_modifyitems(config, items):
    """Mark the slow tiers (folders SLOW_TIERS) `system`, so that `make check` (`pytest -m "not system and not
    platform"`) runs the rest; the tests that need an emulator, a cross toolchain or a sanitizer are marked
    `platform` where they are. The tests marked `long` first (a stable sort): the xdist workers take tests in this
    order, and a test of a minute started last would leave the other worker idle until it ends."""
    for item in items:
        parts = Path(str(item.fspath)).relative_to(ROOT / "tests").parts
        if parts and parts[0] in SLOW_TIERS:
            item.add_marker(pytest.mark.system)
    items.sort(key=lambda item: item.get_closest_marker("long") is None)


@pytest.fixture(scope="session")
def built_fmus() -> dict:
    """Model name -> path of every FMU the checkout's build made (fmus/*.fmu); fails if there are none."""
    found = {p.stem: p for p in sorted(FMU_DIR.glob("*.fmu"))}
    if not found:
        pytest.fail(f"no FMUs in {FMU_DIR}: run `usmforce build` (make test does)")
    return found


@pytest.fixture(scope="session")
def ssp_folder():
    """The checkout's SSP folder (ssp/, with its FMU copies), opened once for the session."""
    from usmforce.ssp.read import SspFolder
    if not (SSP_DIR / "resources" / "USMPlant.fmu").is_file():
        pytest.fail(f"{SSP_DIR}: no FMUs in resources/: run `usmforce build` (make test does)")
    with SspFolder(SSP_DIR) as folder:
        yield folder


def fmu_path(model: str) -> Path:
    path = FMU_DIR / f"{model}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} missing: run `usmforce build` (make test does)")
    return path


def native_fmu_path(model: str) -> Path:
    path = FMU_DIR / "native" / f"{model}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} missing: run `usmforce build` (make test does)")
    return path


def build_stamp(fmu: Path) -> str:
    """The generationDateAndTime of a built FMU's modelDescription (FMI 2.0 or 3.0)."""
    from fmpy import read_model_description
    return read_model_description(str(fmu)).generationDateAndTime


def assert_same_build(fresh: Path, shipped: Path) -> None:
    """A build of the same sources as the checkout's FMU `shipped` (and its stamp, build_stamp) is byte-identical to
    it: the reproducible build, with the checkout's build as the first of the two builds. Sources that differ (a
    native FMU's sources/, a pythonfmu FMU's resources/: its Python code) say that the checkout's build is older
    than its sources, not that the build is not reproducible."""
    with zipfile.ZipFile(fresh) as a, zipfile.ZipFile(shipped) as b:
        def sources(zf):
            return {n: zf.read(n) for n in zf.namelist() if n.startswith(("sources/", "resources/"))}
        if sources(a) != sources(b):
            pytest.fail(f"{shipped} was built from other sources than the checkout's: run `usmforce build` (make test does)")
    assert fresh.read_bytes() == shipped.read_bytes(), f"two builds of {shipped.name} differ"


def run_fmu(model: str, params: dict, stop: float, h: float = 1e-3, inputs=None,
            outputs=("x", "f", "x_true", "v_true", "f_true"), name: str = "dut", flavour: str = "python"):
    """Step one FMU (pythonfmu, or `flavour="native"`) from t = 0 to `stop` with communication step h;
    inputs: name -> f(t).

    Returns (t, Y) with Y[k] the outputs at t[k] = k h (row 0: after initialisation).
    """
    n = int(round(stop / h))
    inputs = inputs or {}
    path = fmu_path(model) if flavour == "python" else native_fmu_path(model)
    with FmuInstance(path, name) as fmu:
        fmu.set(params)
        fmu.initialize(0.0)
        in_names = list(inputs)
        Y = np.empty((n + 1, len(outputs)))
        Y[0] = fmu.get(list(outputs))
        for k in range(n):
            t = k * h
            if in_names:
                fmu.set_inputs(in_names, [inputs[nm](t) for nm in in_names])
            fmu.do_step(t, h)
            Y[k + 1] = fmu.get(list(outputs))
    return np.arange(n + 1) * h, Y


def isclose(a, b, rel=0.0, abs=0.0):
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs)


def loop_wiring(i: int, md) -> list[str]:
    """The C hosts' --out and --input arguments of the i-th FMU of the closed loop (0 controller, 1 plant,
    2 reference; `md` its fmpy model description): its outputs, the controller's inputs x, f from the plant
    and f_ref from the reference, the plant's u from the controller."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = ["--out", ",".join(f"{v.name}={v.valueReference}" for v in md.modelVariables if v.causality == "output")]
    if i == 0:
        args += ["--input", f"{vr['x']}<1.x", "--input", f"{vr['f']}<1.f", "--input", f"{vr['f_ref']}<2.f_ref"]
    elif i == 1:
        args += ["--input", f"{vr['u']}<0.u"]
    return args


def fmi_host_loop_args(dirs, instances=None, platform: str = "linux64", path=str) -> list[str]:
    """tests/native/fmi_host.c's arguments for the closed loop of unzipped native FMUs `dirs` in the order
    controller, plant, reference: each one's binary for `platform` (linux64 or win64; `path`: how the host
    names a file, e.g. a Wine path), resources, GUID and loop_wiring."""
    from fmpy import read_model_description
    args = []
    for i, where in enumerate(dirs):
        where = Path(where)
        md = read_model_description(str(where / "modelDescription.xml"))
        binary = where / "binaries" / platform / f"{md.modelName}{'.dll' if platform == 'win64' else '.so'}"
        args += ["--so", path(binary), "--resources", (where / "resources").as_uri(), "--guid", md.guid]
        if instances is not None:
            args += ["--instance", instances[i]]
        args += loop_wiring(i, md)
    return args


WHOLE_SUITE = os.environ.get("USMF_WHOLE_SUITE") == "1"
#: how many runs paper_suite_sample takes in both orders: 24, or with USMF_WHOLE_SUITE=1 the suite's 58
PAPER_SAMPLE_RUNS = 58 if WHOLE_SUITE else 24


def paper_suite_sample(mode: str | None = None) -> list:
    """(part, run id, Scenario) of the paper suite's runs (native flavour, first noise seed) that the tests which
    compare whole runs in another host take: in each part (Tables I-III, Fig. 7) the first run of each law in each
    order (`mode`: one order only), 24 of the 58; every law in both orders in Table II and Fig. 7, the Table I and
    III plants and overrides once. Those 24 are the distinct code paths of a host: the other runs differ from them
    only in parameter values (frequency, k_i, layers). USMF_WHOLE_SUITE=1 takes all 58 (docs/native.md: what the
    whole suite measured)."""
    from usmforce.studies.suite import first_seed_runs, load_suite
    out, seen = [], set()
    for title, _, runs in load_suite("paper", flavour="native"):
        for run_id, _, sc in first_seed_runs(runs):
            key = (title, sc.variant, sc.mode)
            if (mode is None or sc.mode == mode) and (WHOLE_SUITE or key not in seen):
                seen.add(key)
                out.append((title, run_id, sc))
    return out


def paper_suite_ssp_host_runs() -> list:
    """(run id, scenario, arguments) of tests/native/ssp_host.c for the runs of paper_suite_sample (Tables I-III,
    Fig. 7; both orders): the scenario's variant, order, stop time, step and parameter values (its .ssv overlays and
    overrides as --set); the SSP folder (scenario.system) is the caller's to add. Scenarios are
    looked up from the current folder: run it in ROOT (its ./ssp/native is the checkout's build)."""
    from usmforce.experiments.run import parameter_overrides
    from usmforce.ssp.read import SspFolder
    out = []
    for _, run_id, sc in paper_suite_sample():
        with SspFolder(sc.system) as folder:
            sets = [arg for comp, values in parameter_overrides(sc, folder).items()
                    for name, value in values.items() for arg in ("--set", f"{comp}.{name}={value!r}")]
        out.append((run_id, sc, ["--variant", sc.variant, *(["--jacobi"] if sc.mode == "jacobi" else []),
                                 "--stop", repr(sc.stop_time), "--step", repr(sc.step_size), *sets]))
    return out


PAPER_LOOP_STEPS = 10_000   # the paper's 10 s loop at 1 ms


def paper_loop_args(law: str, dirs: dict, mode: str, platform: str = "linux64", path=str) -> list[str]:
    """fmi_host's arguments for the paper loop law -> plant -> reference over PAPER_LOOP_STEPS steps, in `mode`
    (gauss-seidel or jacobi); dirs: model -> unzipped native FMU; platform, path: as fmi_host_loop_args."""
    return (["--steps", str(PAPER_LOOP_STEPS), "--h", "0.001"] + (["--jacobi"] if mode == "jacobi" else [])
            + fmi_host_loop_args([dirs[m] for m in (law, "USMPlant", "ForceReference")],
                                 ["controller", "plant", "reference"], platform, path))


def run_host(cmd, out: Path, timeout: float = 300) -> str:
    """A C host's rows: its stdout written to the file `out` (no pipe), which is returned as text; the host must
    exit 0 with nothing on stderr."""
    import subprocess
    with open(out, "w") as fp:
        proc = subprocess.run(cmd, stdout=fp, stderr=subprocess.PIPE, text=True, env={}, timeout=timeout)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    return out.read_text()


def laws() -> list[str]:
    """The project's control laws (usmforce.controllers.LAWS, in its order): what every tier that runs each law
    takes as its parameters."""
    from usmforce.controllers import LAWS
    return list(LAWS)


MODES = ("gauss-seidel", "jacobi")   # the master orders


def session_temp(tmp_path_factory) -> Path:
    """The session's temporary folder, the same for every xdist worker (the parent of the workers' own)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def made_once(tmp_path_factory, name: str, make) -> Path:
    """The session's one copy of `name` (a file or folder in session_temp/shared): `make(path)` makes it in the
    first worker that asks, under a lock; the other worker waits for it and takes the same. A failed `make`
    leaves no copy (the next one to ask makes it again, and fails with its own message)."""
    root = session_temp(tmp_path_factory) / "shared"
    root.mkdir(exist_ok=True)
    path, done = root / name, root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.is_file():
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
            make(path)
            done.touch()
    return path


def unzip(fmu: Path, where: Path) -> Path:
    where.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    return where


HOST_CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]
HERE_NATIVE = ROOT / "tests" / "native"
FMI3_HEADERS = ROOT / "fmu_runtime" / "c" / "fmi3"


def compile_host(cc: str, source: str, exe: Path, libs=("-ldl", "-lm")) -> Path:
    """tests/native/<source>.c (fmi_host, fmi3_host, ssp_host) built by the compiler `cc` with the hosts' flags."""
    cmd = [cc, *HOST_CFLAGS, "-I", str(FMI3_HEADERS), "-I", str(HERE_NATIVE), "-o", str(exe),
           str(HERE_NATIVE / f"{source}.c"), *libs]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr.strip(), " ".join(cmd) + "\n" + proc.stderr
    return exe


def fmi3_loop_args(dirs, platform: str, path=str) -> list[str]:
    """tests/native/fmi3_host.c's arguments for the closed loop of unzipped FMI 3.0 FMUs `dirs` in the order
    controller, plant, reference (as fmi_host_loop_args): `platform` the FMI 3.0 platform folder (x86_64-linux,
    aarch64-linux, x86_64-windows), `path` how the host names a file (a Wine path)."""
    from fmpy import read_model_description
    args = []
    suffix = ".dll" if platform.endswith("-windows") else ".so"
    for i, where in enumerate(dirs):
        md = read_model_description(str(Path(where) / "modelDescription.xml"))
        args += ["--so", path(Path(where) / "binaries" / platform / f"{md.modelName}{suffix}"), "--token", md.guid,
                 "--instance", md.modelName, *loop_wiring(i, md)]
    return args


def paper_loop3_args(law: str, dirs: dict, mode: str, platform: str = "x86_64-linux", path=str) -> list[str]:
    """fmi3_host's arguments for the paper loop (as paper_loop_args) of the unzipped FMI 3.0 FMUs `dirs`."""
    return (["--steps", str(PAPER_LOOP_STEPS), "--h", "0.001"] + (["--jacobi"] if mode == "jacobi" else [])
            + fmi3_loop_args([dirs[m] for m in (law, "USMPlant", "ForceReference")], platform, path))


class Linux64PaperLoop:
    """The Linux reference of every platform tier: the checkout's native FMI 2.0 FMUs (fmus/native) unzipped,
    tests/native/fmi_host.c built by gcc, and the rows of its paper loop (paper_loop_args: 10 s at 1 ms) of each
    law in each master order on the shipped linux64 binaries, each computed once in the session (made_once) and
    compared by the win64, aarch64, FMI 3.0 and linked-sources tiers; also the FMI 3.0 FMUs (fmus/fmi3) unzipped.
    The tiers build what they compile from these folders' sources/, so that one session compares one build."""

    VERSIONS = ("native", "fmi3")   # fmus/native (FMI 2.0), fmus/fmi3

    def __init__(self, tmp_path_factory):
        self._factory = tmp_path_factory
        models = {v: sorted(p.stem for p in (FMU_DIR / v).glob("*.fmu")) for v in self.VERSIONS}
        for version, found in models.items():
            if not found:
                pytest.fail(f"no FMUs in {FMU_DIR / version}: run `usmforce build` (make test does)")
        # both versions unzipped at once: every tier then compares the same build, even if fmus/ is built again
        # while the session runs
        where = made_once(tmp_path_factory, "unzipped",
                          lambda where: [unzip(FMU_DIR / v / f"{m}.fmu", where / v / m) for v in models for m in models[v]])
        self._dirs = {v: {m: where / v / m for m in found} for v, found in models.items()}
        self.dirs = self._dirs["native"]
        self.host = made_once(tmp_path_factory, "fmi_host-linux64",
                              lambda exe: compile_host(shutil.which("gcc") or "cc", "fmi_host", exe))

    def fmi3_dirs(self) -> dict:
        return self._dirs["fmi3"]

    def rows(self, law: str, mode: str) -> str:
        """The reference rows of the paper loop of `law` in `mode` (fmi_host's CSV: a header, then
        PAPER_LOOP_STEPS + 1 rows)."""
        out = made_once(self._factory, f"linux64-{law}-{mode}.csv",
                        lambda out: run_host([str(self.host), *paper_loop_args(law, self.dirs, mode)], out))
        text = out.read_text()
        assert len(text.splitlines()) == PAPER_LOOP_STEPS + 2, f"{out}: not the paper loop's rows"
        return text


@pytest.fixture(scope="session")
def linux64_paper_loop(tmp_path_factory) -> Linux64PaperLoop:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed for the C hosts")
    return Linux64PaperLoop(tmp_path_factory)


def first_difference(what: str, expected: str, got: str, skip_header: bool = False) -> str | None:
    """None if the CSV texts `expected` and `got` are equal (from row 1 on with skip_header: the FMI 2.0 and 3.0
    hosts name their columns differently), else which row and columns differ first."""
    a, b = expected.splitlines(), got.splitlines()
    if skip_header:
        a, b = a[1:], b[1:]
    if a == b:
        return None
    if len(a) != len(b):
        return f"{what}: {len(b)} rows, expected {len(a)}"
    row = next(i for i, (x, y) in enumerate(zip(a, b)) if x != y)
    cols = [j for j, (x, y) in enumerate(zip(a[row].split(","), b[row].split(","))) if x != y]
    header = expected.splitlines()[0].split(",")
    return f"{what}: differs from row {row + (0 if skip_header else -1)} in {[header[j] for j in cols if j < len(header)]}"


def cores_spec_run(spec: dict, law_overrides: dict | None = None):
    """The tests' oracle: (Result, metrics) of a loop spec (usmforce.batch.tasks.loop_spec) on the pure Python cores
    in one process (usmforce.cosim.cores, no FMU), as the production path (simulate_spec_fmus, the native FMUs in
    the master) must give them bit for bit. A registered law only; raises on failure."""
    import importlib
    from usmforce.controllers import LAWS
    from usmforce.cosim.cores import simulate_cores
    from usmforce.cosim.master import Result
    from usmforce.experiments import metrics as metrics_mod
    assert spec["variant"] is not None, "the cores' loop runs the registered laws, not a controller FMU"
    law = dict(spec["law"], **(law_overrides or {}))
    names, data = simulate_cores(spec["variant"], spec["plant"], law, spec["reference"], spec["stop"], spec["step"],
                                 mode=spec["mode"], command_delay=spec.get("command_delay", 0),
                                 zero_start=spec.get("zero_start", False), dropout_steps=spec.get("dropout_steps", ()))
    resolved = importlib.import_module(LAWS[spec["variant"]].__module__).validate(law)
    result = Result(list(names), data, {"u_limit": resolved.get("u_max", metrics_mod.U_LIMIT)})
    return result, metrics_mod.compute(result, spec["window"], spec["settle_band"])
