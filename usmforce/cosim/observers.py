"""Observers of a run (libcosim's term): what watches the loop without steering it.

`Recorder` writes row k (time t_k, then the recorded outputs) at the record point of every step
into a preallocated array; `Progress` passes (k, n_steps) to a callback after every
`every`-th step. The loop (usmforce.cosim.stepping) calls `Recorder.sample` once per step and
`Progress.report` only at the steps it was given as report points, so neither costs a test per
step.
"""
from __future__ import annotations

import numpy as np

from usmforce.fmi.fmu import FmuError


class Recorder:
    """Rows t_k, then the recorded outputs, k = 0 .. n_steps (NaN until written)."""

    def __init__(self, units: list, wanted: list | None, n_steps: int):
        by_name = {u.name: u for u in units}
        wanted = list(wanted or [f"{u.name}.{n}" for u in units for n in u.calls.outputs])
        sources = []                 # (column, output memoryview, output index)
        self.columns = []            # (unit, output index) of columns 1 .. width-1 (for a compiled loop)
        for c, w in enumerate(wanted, 1):
            comp, _, var = w.partition(".")
            if comp not in by_name or var not in by_name[comp].calls.outputs:
                raise FmuError(f"cannot record {w!r}: no such component output")
            u = by_name[comp]
            sources.append((c, u.calls.out_view, u.calls.outputs.index(var)))
            self.columns.append((u, u.calls.outputs.index(var)))
        self.names = ["time"] + wanted
        self.width = len(self.names)
        self.data = np.full((n_steps + 1, self.width), np.nan)
        self._flat = memoryview(self.data).cast("B").cast("d")   # row k starts at k * width
        # runs of columns that copy consecutive outputs of one unit: one slice copy each
        runs = []                    # [first column, view, first output index, length]
        for c, view, j in sources:
            last = runs[-1] if runs else None
            if last and last[1] is view and last[0] + last[3] == c and last[2] + last[3] == j:
                last[3] += 1
            else:
                runs.append([c, view, j, 1])
        self._single = tuple((c, view, j) for c, view, j, n in runs if n == 1)
        # the source slice is cut once: a memoryview of the same memory, read at every step
        self._slices = tuple((c, c + n, view[j:j + n]) for c, view, j, n in runs if n > 1)

    def sample(self, k: int, t: float) -> None:
        flat, base = self._flat, k * self.width
        flat[base] = t
        for c, view, j in self._single:
            flat[base + c] = view[j]
        for c0, c1, outputs in self._slices:
            flat[base + c0:base + c1] = outputs

    def rows(self, n: int) -> np.ndarray:
        """The first n rows (a view)."""
        return self.data[:n]


class Progress:
    """Calls `callback(k, n_steps)` after step k for k = 0, every, 2 every, ... < n_steps; a callback that returns
    False stops the run there (report says so: the loop raises usmforce.cosim.stepping.Stopped)."""

    def __init__(self, callback, n_steps: int, every: int | None = None):
        self.callback, self.n_steps = callback, n_steps
        self.every = every or max(1, n_steps // 100)

    def points(self) -> range:
        return range(0, self.n_steps, self.every)

    def report(self, k: int) -> bool:
        """False: the callback asked to stop after step k."""
        return self.callback(k, self.n_steps) is not False
