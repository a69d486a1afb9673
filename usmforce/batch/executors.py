"""Executors: run tasks in local worker processes (default) or on a dask.distributed cluster."""
from __future__ import annotations

import os
import time

from usmforce.batch import BatchError
from usmforce.batch.bundle import dask_call, local_call, worker_init

class LocalExecutor:
    """Worker processes on this machine (ProcessPoolExecutor, spawn), one task per worker at a time.

    A worker that dies (killed, crashed in an FMU) breaks the pool: the pool is restarted and the
    runs that were in flight are resubmitted; a run in flight during two such deaths is failed.
    """

    def __init__(self, workers: int | None = None, payload=None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.payload = payload
        self.description = f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"
        self._pool = None

    def _start(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=worker_init, initargs=(self.payload,))

    def imap(self, fn, items):
        """Yield (key, result, error) as tasks finish; items: [(key, args)]."""
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        if self._pool is None:
            self._start()
        pending, inflight, deaths = deque(items), {}, {}
        while pending or inflight:
            while pending and len(inflight) < self.workers:
                key, args = pending.popleft()
                inflight[self._pool.submit(local_call, fn, *args)] = (key, args)
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                key, args = inflight.pop(fut)
                try:
                    yield key, fut.result(), None
                except BrokenProcessPool:
                    broken = True
                    inflight[fut] = (key, args)
                except Exception as exc:
                    yield key, None, f"{type(exc).__name__}: {exc}"
            if broken:
                lost = list(inflight.values())
                inflight.clear()
                self._kill()
                self._start()
                for key, args in reversed(lost):
                    deaths[key] = deaths.get(key, 0) + 1
                    if deaths[key] >= 2:
                        yield key, None, "a worker process died twice while this run was in flight (crash in the run?)"
                    else:
                        pending.appendleft((key, args))

    def _kill(self):
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # our own worker processes, by object
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5)

    def close(self):
        """Let idle workers exit normally (they remove their bundle folder), then stop the rest."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.join(10)
            if p.is_alive():
                p.terminate()
                p.join(5)


class DaskExecutor:
    """The same tasks on an existing dask.distributed cluster (scheduler address or a Client)."""

    def __init__(self, scheduler, payload=None):
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover
            raise BatchError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
        self._own = not hasattr(scheduler, "submit")
        try:
            self.client = Client(scheduler, timeout="10s") if self._own else scheduler
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"cannot reach the dask scheduler at {scheduler!r}: {exc}") from None
        self.description = f"dask cluster at {self.client.scheduler.address}"
        info = self.client.scheduler_info()
        nthreads = [w.get("nthreads", 1) for w in info.get("workers", {}).values()]
        self.workers = len(nthreads)
        if any(n > 1 for n in nthreads):
            self.description += " (workers with several threads run one task at a time: start them with --nthreads 1)"
        self._payload = self.client.scatter(payload, broadcast=True) if payload is not None else None
        self._futures = []

    def imap(self, fn, items):
        from distributed import as_completed
        futures = {}
        for key, args in items:
            fut = self.client.submit(dask_call, fn, self._payload, *args, pure=False, key=f"usmforce-{key}-{time.time_ns()}")
            futures[fut] = key
        self._futures = list(futures)
        for fut in as_completed(list(futures)):
            key = futures[fut]
            try:
                yield key, fut.result(), None
            except Exception as exc:  # KilledWorker, lost connection, ...: this run failed
                yield key, None, f"{type(exc).__name__}: {exc}"
            fut.release()

    def close(self):
        try:
            if self._futures:
                self.client.cancel(self._futures)
        finally:
            if self._own:
                self.client.close()


def executor(workers=None, scheduler=None, payload=None):
    return DaskExecutor(scheduler, payload) if scheduler else LocalExecutor(workers, payload)


