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

def make_bundle(runs: list) -> tuple:
    """(digest, zip bytes, {run id: scenario table with paths inside the bundle})."""
    buf = io.BytesIO()
    names = {}   # absolute path -> bundle path
    tables = {}
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        def add_file(p: Path, arc: str) -> None:
            info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, p.read_bytes())

        def system(p: str) -> str:
            if p not in names:
                arc = f"sys{len(names)}"
                src = Path(p)
                if src.is_dir():
                    for f in sorted(src.glob("*.ssd")):
                        add_file(f, f"{arc}/{f.name}")
                    for f in sorted((src / "resources").glob("*")):
                        if f.suffix in (".fmu", ".ssv"):
                            add_file(f, f"{arc}/resources/{f.name}")
                elif src.is_file():
                    with zipfile.ZipFile(src) as ssp:
                        for info in ssp.infolist():
                            if not info.is_dir():
                                zf.writestr(zipfile.ZipInfo(f"{arc}/{info.filename}", date_time=(1980, 1, 1, 0, 0, 0)),
                                            ssp.read(info))
                # a missing system stays missing: the run fails with the SSP reader's message
                names[p] = arc
            return BUNDLE + names[p]

        def single(p: str) -> str:
            if p not in names:
                arc = f"files/{len(names)}_{Path(p).name}"
                if Path(p).is_file():
                    add_file(Path(p), arc)
                names[p] = arc
            return BUNDLE + names[p]

        for run in runs:
            t = json.loads(json.dumps(run.raw))
            t.pop("flavour", None)   # the flavour picked the system: the bundle ships that one
            t["system"] = system(str(run.scenario.system))
            if isinstance(t.get("controller_fmu"), str):
                t["controller_fmu"] = single(t["controller_fmu"])
            for comp, sets in (t.get("parameter_sets") or {}).items():
                t["parameter_sets"][comp] = [single(s) if s.endswith(".ssv") else s for s in sets]
            tables[run.id] = t
    data = buf.getvalue()
    return hashlib.sha256(data).hexdigest(), data, tables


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


def worker_init(payload) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the client's: it stops the workers
    threading.Thread(target=watch_parent, args=(os.getppid(),), name="usmforce-parent-watch", daemon=True).start()
    WORKER["payload"] = payload
    bundle_root(payload)


def local_call(fn, *args):
    with WORKER["lock"]:
        return fn(WORKER.get("payload"), *args)


def dask_call(fn, payload, *args):
    with WORKER["lock"]:
        return fn(payload, *args)
