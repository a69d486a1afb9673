"""The bundle: the files a batch's runs need (SSP folders or archives with their FMUs, extra .ssv
files, replacement controller FMUs), zipped once on the client and extracted once per worker
process; and the worker side of a local pool (its set-up, its guard against a dead client)."""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
import threading
import time
import zipfile
from pathlib import Path


BUNDLE = "@bundle/"

class Bundle:
    """A zip being filled with the files runs need: `system(path)` adds an SSD folder (its SSDs, FMUs and .ssv sets)
    or an .ssp archive, `file(path)` one file; each returns the path inside the bundle (BUNDLE + its name there;
    localize turns it into the worker's path). A missing file stays missing: the run fails with its reader's
    message. `payload()`: (sha256, zip bytes), what the executors ship."""

    def __init__(self):
        self._buf = io.BytesIO()
        self._zf = zipfile.ZipFile(self._buf, "w", zipfile.ZIP_STORED)
        self._names = {}   # absolute path -> bundle path

    def _add(self, data: bytes, arc: str) -> None:
        self._zf.writestr(zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0)), data)

    def system(self, p: str) -> str:
        p = str(p)
        if p not in self._names:
            arc = f"sys{len(self._names)}"
            src = Path(p)
            if src.is_dir():
                for f in sorted(src.glob("*.ssd")):
                    self._add(f.read_bytes(), f"{arc}/{f.name}")
                for f in sorted((src / "resources").glob("*")):
                    if f.suffix in (".fmu", ".ssv"):
                        self._add(f.read_bytes(), f"{arc}/resources/{f.name}")
            elif src.is_file():
                with zipfile.ZipFile(src) as ssp:
                    for info in ssp.infolist():
                        if not info.is_dir():
                            self._add(ssp.read(info), f"{arc}/{info.filename}")
            self._names[p] = arc
        return BUNDLE + self._names[p]

    def file(self, p: str) -> str:
        """One file (an FMU) under its own name, files/<n>/<name>: a run's provenance names the FMU file."""
        p = str(p)
        if p not in self._names:
            arc = f"files/{len(self._names)}/{Path(p).name}"
            if Path(p).is_file():
                self._add(Path(p).read_bytes(), arc)
            self._names[p] = arc
        return BUNDLE + self._names[p]

    def payload(self) -> tuple:
        self._zf.close()
        data = self._buf.getvalue()
        return hashlib.sha256(data).hexdigest(), data


def make_bundle(runs: list, plans: dict) -> tuple:
    """(digest, zip bytes, {run id: (scenario table, plan table with its FMUs' paths inside the bundle)}): the
    bundle holds the FMUs the runs' plans (usmforce.experiments.run.RunPlan, resolved on the client) name, each
    once; a worker runs a plan as it is, without the SSP. The scenario table keeps the client's paths (the run's
    provenance names them)."""
    bundle, tables = Bundle(), {}
    for run in runs:
        t = json.loads(json.dumps(run.raw))
        t.pop("flavour", None)   # the flavour picked the system: its path stays in the table
        t["system"] = str(run.scenario.system)
        p = plans[run.id].table()
        for spec in p["specs"]:
            spec["fmu"] = bundle.file(spec["fmu"])
        tables[run.id] = (t, p)
    return (*bundle.payload(), tables)


WORKER = {"bundles": {}, "lock": threading.Lock()}


def bundle_root(payload) -> Path | None:
    if payload is None:
        return None
    digest, data = payload
    root = WORKER["bundles"].get(digest)
    if root is None:
        import atexit
        from multiprocessing import util
        root = Path(tempfile.mkdtemp(prefix="usmforce_batch_"))
        from usmforce.fmi.fmu import extract_zip  # the same rules as every archive: no entry may leave the folder
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                extract_zip(zf, root, "FMU bundle")
        except BaseException:     # a refused entry, disk full: no folder left behind
            shutil.rmtree(root, ignore_errors=True)
            raise
        atexit.register(shutil.rmtree, root, True)   # a dask worker process
        # a multiprocessing worker ends with os._exit, skipping atexit: its exit runs these instead
        util.Finalize(None, shutil.rmtree, args=(root, True), exitpriority=10)
        WORKER["bundles"][digest] = root
    return root


def localize(value, root: Path):
    if isinstance(value, str) and value.startswith(BUNDLE):
        return str(root / value[len(BUNDLE):])
    if isinstance(value, list):
        return [localize(v, root) for v in value]
    if isinstance(value, dict):
        return {k: localize(v, root) for k, v in value.items()}
    return value


PARENT_POLL_S = 0.5   # how often a local worker checks that its client is alive


def watch_parent(parent: int) -> None:
    """A local worker's guard: when its client dies (even by SIGKILL, which runs no clean-up in the
    client) the worker is re-parented; it then removes its bundle folders and exits at once."""
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            for root in list(WORKER["bundles"].values()):
                shutil.rmtree(root, ignore_errors=True)
            os._exit(1)


def keep_extracted(root: Path | None) -> None:
    """In a worker process: its FMUs are extracted once for all its runs (usmforce.fmi.fmu.KEEP_EXTRACTED), into
    the bundle's folder `root`, or without a bundle (the tuner's local workers) into a folder of the worker's own;
    either is removed when the worker ends, as the bundle is."""
    from usmforce.fmi import fmu
    if fmu.KEEP_EXTRACTED is not None and fmu.KEEP_EXTRACTED.is_dir():
        return
    if root is None:
        from multiprocessing import util
        root = Path(tempfile.mkdtemp(prefix="usmforce_worker_"))
        util.Finalize(None, shutil.rmtree, args=(root, True), exitpriority=10)
        WORKER["bundles"]["(the worker's own)"] = root     # removed by watch_parent too
    (root / "extracted_fmus").mkdir(exist_ok=True)
    fmu.KEEP_EXTRACTED = root / "extracted_fmus"


def worker_init(payload) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's: it stops the workers
    threading.Thread(target=watch_parent, args=(os.getppid(),), name="usmforce-parent-watch", daemon=True).start()
    WORKER["payload"] = payload
    keep_extracted(bundle_root(payload))


def local_call(fn, *args):
    with WORKER["lock"]:
        return fn(WORKER.get("payload"), *args)


def dask_call(fn, payload, *args):
    with WORKER["lock"]:
        keep_extracted(bundle_root(payload))
        return fn(payload, *args)
