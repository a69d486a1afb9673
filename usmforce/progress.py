"""Progress and messages on stderr: one mechanism for `run`, `suite`, `batch` and `tune`.

- A finished run (or a tuning generation, a batch's set-up line) is one plain line, logged at
  INFO level on the `usmforce` logger: `-q` hides it, stdout never gets it.
- Progress within a run (percent of the simulated time) is drawn with carriage returns only when
  stderr is a terminal and INFO is on; redirected to a file or a pipe, nothing is drawn, so a log
  holds whole lines only.

The library itself configures no handler: `usmforce.simulate` from a script is silent unless the
script sets up logging. The command line calls `configure(verbosity)`: -1 (`-q`): warnings and
errors only; 0: progress lines; 1 (`-v`): also debug messages, among them every message the FMUs
log through the FMI logger callback.
"""
from __future__ import annotations

import logging
import sys
import time

LOG = logging.getLogger("usmforce")


class _StderrHandler(logging.StreamHandler):
    """Writes to the current sys.stderr (looked up at every message: pytest and redirections swap it)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # logging.StreamHandler.__init__ assigns it
        pass

    def emit(self, record):
        REPORTER.clear()
        super().emit(record)


def configure(verbosity: int = 0) -> None:
    """Send the `usmforce` logger to stderr: -1 warnings only, 0 info (progress lines), >= 1 debug."""
    level = logging.WARNING if verbosity < 0 else logging.INFO if verbosity == 0 else logging.DEBUG
    for h in list(LOG.handlers):
        if isinstance(h, _StderrHandler):
            LOG.removeHandler(h)
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s" if verbosity < 1 else "%(levelname)s %(name)s: %(message)s"))
    LOG.addHandler(handler)
    LOG.setLevel(level)
    LOG.propagate = False


LONG_RUN_S = 3.0      # a run that has taken this long shows its ETA [s]
LINE_EVERY_S = 10.0   # off a terminal, a progress line this often past LONG_RUN_S [s]


class Reporter:
    """The one progress mechanism. `line(text)`: a finished item, one plain line (INFO);
    `fraction(k, n)`: progress within the current item, drawn only on a terminal."""

    def __init__(self):
        self._drawn = 0

    @staticmethod
    def drawing() -> bool:
        try:
            return sys.stderr.isatty() and LOG.isEnabledFor(logging.INFO) and bool(LOG.handlers)
        except (AttributeError, ValueError):  # a closed or replaced stream
            return False

    def fraction(self, k: int, n: int, label: str = "", eta: float | None = None) -> None:
        if not self.drawing():
            return
        text = f"\r  {label + ' ' if label else ''}{100 * k // max(n, 1):3d} %" + \
            (f", ETA {eta:.0f} s  " if eta is not None else "")
        sys.stderr.write(text)
        sys.stderr.flush()
        self._drawn = max(self._drawn, len(text))

    def clear(self) -> None:
        if self._drawn:
            try:
                sys.stderr.write("\r" + " " * self._drawn + "\r")
                sys.stderr.flush()
            except (AttributeError, ValueError):
                pass
            self._drawn = 0

    def line(self, text: str) -> None:
        self.clear()
        LOG.info(text)

    __call__ = line   # a Reporter is an `echo` for run_suite, run_batch and tune

    def callback(self, label: str = ""):
        """A master progress callback (k, n): on a terminal `label NN %` drawn in place, with the ETA once the run
        has taken LONG_RUN_S; elsewhere (a log, a pipe) past LONG_RUN_S a whole line every LINE_EVERY_S,
        `label: NN % after T s, ETA E s`, so that a long run is never silent."""
        t0, due = time.perf_counter(), [LONG_RUN_S]

        def progress(k, n):
            elapsed = time.perf_counter() - t0
            eta = elapsed * (n - k) / k if k > 0 else None
            if self.drawing():
                self.fraction(k, n, label, eta if elapsed >= LONG_RUN_S else None)
            elif elapsed >= due[0] and eta is not None and k < n and LOG.isEnabledFor(logging.INFO):
                due[0] = elapsed + LINE_EVERY_S
                LOG.info(f"  {label + ': ' if label else ''}{100 * k // max(n, 1)} % after {elapsed:.0f} s, "
                         f"ETA {eta:.0f} s")
        return progress


REPORTER = Reporter()


class Tally:
    """Finished items of a known total (the runs of a suite or a batch), one line each through `echo`:
    `[k/n] label  text | done D, failed F, remaining R, X runs/s, ETA T s`, where done counts the
    `already` finished before too."""

    def __init__(self, total: int, echo, already: int = 0, width: int = 40):
        self.total, self.echo, self.already, self.width = total, echo, already, width
        self.done = self.failed = 0
        self.t0 = time.perf_counter()

    def finished(self, label: str, text: str = "", error: str | None = None) -> None:
        if error is None:
            self.done += 1
        else:
            self.failed += 1
            text = "FAILED: " + " ".join(str(error).split())[:160]
        k = self.done + self.failed
        elapsed = time.perf_counter() - self.t0
        rate = k / elapsed if elapsed > 0 else 0.0
        remaining = self.total - k
        eta = remaining / rate if rate > 0 else float("nan")
        self.echo(f"[{k}/{self.total}] {label:<{self.width}} {text} | done {self.done + self.already}, "
                  f"failed {self.failed}, remaining {remaining}, {rate:.2f} runs/s, ETA {eta:.0f} s")
