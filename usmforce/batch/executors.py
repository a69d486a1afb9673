"""Executors: run tasks in local worker processes (default) or on a dask.distributed cluster."""
from __future__ import annotations

import os
import time

from usmforce.batch import BatchError
from usmforce.errors import EXIT_FAILED
from usmforce.batch.bundle import dask_call, local_call, worker_init
from usmforce.progress import LOG


class ClusterLost(BatchError):
    """The dask cluster went away during a batch (scheduler gone, or no worker left): the runs that
    finished are kept; the runner adds their count and how to resume."""

    exit_code = EXIT_FAILED

class LocalExecutor:
    """Worker processes on this machine (ProcessPoolExecutor, spawn), one task per worker at a time.

    A worker that dies (killed, crashed in an FMU) breaks the pool: the pool is restarted, a warning
    line names the runs that were in flight, and they are resubmitted; a run in flight during two
    such deaths is failed.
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
                LOG.warning("a worker process died (killed, or crashed in an FMU); the %d worker%s restarted, "
                            "the run%s in flight then again: %s", self.workers, "s are" if self.workers > 1 else " is",
                            "s" if len(lost) > 1 else "", ", ".join(k for k, _ in lost))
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

    POLL_S = 5.0     # how often a batch waiting for results asks whether the cluster is still there
    GRACE_S = 30.0   # how long no worker at all is taken for a restart (a nanny's), not for a lost cluster

    def imap(self, fn, items):
        from concurrent.futures import CancelledError
        from distributed import wait
        futures = {}
        for key, args in items:
            fut = self.client.submit(dask_call, fn, self._payload, *args, pure=False, key=f"usmforce-{key}-{time.time_ns()}")
            futures[fut] = key
        self._futures = list(futures)
        pending, lost_since = set(futures), None
        while pending:
            try:
                done, pending = wait(list(pending), timeout=self.POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                lost = self._lost()
                lost_since = None if lost is None else lost_since or time.monotonic()
                if lost is not None and (self.client.status != "running" or time.monotonic() - lost_since > self.GRACE_S):
                    raise ClusterLost(f"{self.description}: {lost}") from None
                continue
            except CancelledError as exc:  # the scheduler forgot some of them: all workers gone, or cancelled
                lost = self._lost()
                if lost is not None:
                    raise ClusterLost(f"{self.description}: {lost} ({' '.join(str(exc).split()[:6])} ...)") from None
                done = {f for f in pending if f.status == "cancelled"}
                pending = set(pending) - done
                for fut in done:
                    yield futures[fut], None, "the dask scheduler cancelled this run"
                continue
            pending = set(pending)
            for fut in done:
                key = futures[fut]
                try:
                    yield key, fut.result(), None
                except Exception as exc:  # KilledWorker, ...: this run failed; cancelled with no cluster: all is lost
                    lost = self._lost()
                    if lost is not None and (isinstance(exc, CancelledError) or self.client.status != "running"):
                        raise ClusterLost(f"{self.description}: {lost} ({type(exc).__name__}: {exc})") from None
                    yield key, None, f"{type(exc).__name__}: {exc}"
                fut.release()

    def _lost(self) -> str | None:
        """Why the cluster cannot run anything more (scheduler gone, no worker left), or None."""
        if self.client.status not in ("running", "connecting"):
            return f"the connection to the scheduler is {self.client.status}"
        try:
            workers = self.client.scheduler_info().get("workers", {})
        except Exception as exc:  # the scheduler does not answer
            return f"the scheduler does not answer ({type(exc).__name__})"
        return None if workers else "no worker is left on the cluster"

    def close(self):
        try:
            if self._futures:
                self.client.cancel(self._futures)
        finally:
            if self._own:
                self.client.close()


def executor(workers=None, scheduler=None, payload=None):
    return DaskExecutor(scheduler, payload) if scheduler else LocalExecutor(workers, payload)


