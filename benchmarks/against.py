"""`usmforce bench --against REF`: every route of the bench (benchmarks.side) in this checkout and in REF (a
commit, tag or branch of this checkout's git) side by side, so a regression shows in the numbers printed.

1. REF is checked (`git rev-parse`: a clear error for a tree without git or a REF that does not exist) and
   checked out as a temporary git worktree outside the repository (under the system temp dir), with the
   symlinks the editable install needs (usmforce/plant -> ../plant_fmu, ...: pyproject's package-dir);
2. its FMUs are built there by its own `usmforce build` (this interpreter, PYTHONPATH the worktree,
   `python -P -m usmforce.cli`: the cwd does not shadow the PYTHONPATH);
3. one side process per checkout (benchmarks/side.py, run with that checkout as PYTHONPATH and cwd) builds
   its plain C floor, checks its master's rows against it bit for bit, and then runs every route once per
   round; the rounds alternate between the two sides (the order reversed every other round);
4. printed and written (results/bench_against.json and .md): per route the best time of each side and the
   ratio now / REF per round (min, median, max), the same for each side's derived ratios (stepping / floor,
   ...), and whether both give the same rows;
5. the side processes are ended and the worktree removed at the end, also on Ctrl-C or a failure.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIDE = Path(__file__).resolve().with_name("side.py")


class AgainstError(ValueError):
    """A REF or a checkout `bench --against` cannot compare with (the message says why)."""


def _git(checkout: Path, *args: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(["git", "-C", str(checkout), *args], capture_output=True, text=True)
    except FileNotFoundError:
        raise AgainstError("usmforce bench --against needs git (not found on PATH)") from None


def resolve(checkout: Path, ref: str) -> str:
    """The commit REF names in the checkout's git; AgainstError for a tree without git or a REF that is not
    a commit, tag or branch there."""
    if _git(checkout, "rev-parse", "--git-dir").returncode:
        raise AgainstError(f"usmforce bench --against: {checkout} is not a git checkout (no git repository: "
                           f"REF must be a commit, tag or branch of the checkout's git)")
    if ref.startswith("-"):
        raise AgainstError(f"usmforce bench --against {ref!r}: not a commit, tag or branch")
    p = _git(checkout, "rev-parse", "--verify", "--quiet", f"{ref}^{{commit}}")
    if p.returncode or not p.stdout.strip():
        raise AgainstError(f"usmforce bench --against {ref!r}: no such commit, tag or branch in {checkout} "
                           f"(see `git -C {checkout} log --oneline` or `git tag`)")
    return p.stdout.strip()


def link_packages(tree: Path) -> list:
    """The symlinks usmforce/<name> -> ../<folder> of pyproject's [tool.setuptools.package-dir] that a checkout
    run with PYTHONPATH needs (git-excluded, so a fresh worktree lacks them); the links made."""
    try:
        import tomllib
    except ModuleNotFoundError:   # Python 3.10
        import tomli as tomllib
    pyproject = tree / "pyproject.toml"
    dirs = tomllib.loads(pyproject.read_text()).get("tool", {}).get("setuptools", {}).get("package-dir", {}) \
        if pyproject.is_file() else {}
    made = []
    for package, folder in dirs.items():
        parts = package.split(".")
        link, target = tree.joinpath(*parts), tree / folder
        if len(parts) == 2 and parts[0] == "usmforce" and (target / "__init__.py").is_file() and not link.exists():
            link.symlink_to(Path("..") / folder)
            made.append(link)
    return made


def ratio_rows(now: dict, ref: dict) -> list:
    """(name, now / REF per round as (min, median, max)) for every name both have; now, ref: name -> values per
    round (round k of one side beside round k of the other)."""
    rows = []
    for name in now:
        if name in ref:
            per = [a / b for a, b in zip(now[name], ref[name])]
            if per:
                rows.append((name, (min(per), statistics.median(per), max(per))))
    return rows


def render(d: dict) -> str:
    """The markdown tables of a comparison (the dict `against` returns)."""
    now, ref = d["times"]["now"], d["times"]["ref"]
    label = f"REF `{d['ref']}` ({d['ref_commit'][:8]})"
    lines = [f"`usmforce bench --against {d['ref']}`: this checkout ({d['now_commit']}) against {label}, "
             f"{d['rounds']} alternating rounds, {d['date']}; the 10 s Table II loop (BCITSMC, 0.5 Hz S-curve, "
             f"Gauss-Seidel unless noted). A ratio above 1 is slower now.", "",
             "| route | best now | best REF | now / REF per round: min | median | max |", "|---|---|---|---|---|---|"]
    for name, (lo, med, hi) in ratio_rows(now, ref):
        lines.append(f"| {name} | {min(now[name]) * 1e3:.1f} ms | {min(ref[name]) * 1e3:.1f} ms | "
                     f"{lo:.2f} | **{med:.2f}** | {hi:.2f} |")
    only = sorted(set(now) ^ set(ref))
    if only:
        lines += ["", "Only on one side (not compared): " + "; ".join(
            f"{n} ({'now' if n in now else 'REF'})" for n in only) + "."]
    dn, dr = d["derived"]["now"], d["derived"]["ref"]
    lines += ["", "| ratio within a checkout, per round (min / median / max) | now | REF | now / REF (median) |",
              "|---|---|---|---|"]
    for name in dn:
        if name in dr:
            a, b = dn[name], dr[name]
            lines.append(f"| {name} | {min(a):.2f} / {statistics.median(a):.2f} / {max(a):.2f} | "
                         f"{min(b):.2f} / {statistics.median(b):.2f} / {max(b):.2f} | "
                         f"{statistics.median(a) / statistics.median(b):.2f} |")
    rows = d["rows"]
    same = rows["now"]["sha256"] == rows["ref"]["sha256"]
    lines += ["", f"Rows: the plain C loop's 10 s rows are {'bit-identical in both' if same else 'different in the two'} "
                  "checkouts; every master route's rows equal its own checkout's floor's"
              + ("" if not (rows["now"]["differ"] or rows["ref"]["differ"]) else
                 f" EXCEPT now: {rows['now']['differ'] or 'none'}, REF: {rows['ref']['differ'] or 'none'}") + "."]
    for side in ("now", "ref"):
        for note in d["notes"][side]:
            lines.append(f"{side}: {note}")
    return "\n".join(lines) + "\n"


class Side:
    """One checkout's side process (benchmarks/side.py with the checkout as PYTHONPATH and cwd)."""

    def __init__(self, name: str, checkout: Path):
        self.name, self.checkout = name, checkout
        env = dict(os.environ, PYTHONPATH=str(checkout))
        self.err = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen([sys.executable, "-P", str(SIDE)], cwd=checkout, env=env, text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.err)
        self.ready = self._read()
        wrong = [m for m in self.ready.get("modules", []) if not Path(m).resolve().is_relative_to(checkout.resolve())]
        if wrong:
            self.close()
            raise RuntimeError(f"the {name} side imported {wrong}, not the checkout {checkout}'s")

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            self.proc.wait()
            self.err.seek(0)
            raise RuntimeError(f"the {self.name} side ({self.checkout}) ended (exit {self.proc.returncode}):\n"
                               + self.err.read()[-3000:])
        return json.loads(line)

    def round(self) -> dict:
        self.proc.stdin.write("\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        self.err.close()


def build(tree: Path, echo=print) -> None:
    """REF's own `usmforce build` in its worktree (this interpreter, PYTHONPATH the worktree)."""
    cmd = [sys.executable, "-P", "-m", "usmforce.cli", "build"]
    p = subprocess.run(cmd, cwd=tree, env=dict(os.environ, PYTHONPATH=str(tree)), capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError(f"`usmforce build` in the worktree of REF ({tree}) failed (exit {p.returncode}):\n"
                           + (p.stderr or p.stdout)[-3000:])


def against(ref: str, rounds: int = 7, out: Path | None = None, echo=print, checkout: Path | None = None) -> dict:
    """Compare this checkout (its FMUs as built) with REF side by side; see the module's docstring."""
    from usmforce import paths
    checkout = Path(checkout or paths.CHECKOUT).resolve()
    commit = resolve(checkout, ref)
    head = _git(checkout, "rev-parse", "--short", "HEAD").stdout.strip()
    dirty = bool(_git(checkout, "status", "--porcelain", "--untracked-files=no").stdout.strip())
    tmp = Path(tempfile.mkdtemp(prefix="usmforce_bench_against_"))
    tree = tmp / "ref"
    sides = []
    try:
        echo(f"REF {ref} = {commit[:12]}: worktree {tree} ...")
        p = _git(checkout, "worktree", "add", "--detach", str(tree), commit)
        if p.returncode:
            raise RuntimeError(f"git worktree add {tree} {commit} failed:\n{p.stderr}")
        link_packages(tree)
        echo("building REF's FMUs (its `usmforce build`) ...")
        t0 = time.perf_counter()
        build(tree, echo)
        echo(f"built in {time.perf_counter() - t0:.0f} s; starting both sides (each builds its floor, checks its rows) ...")
        for name, where in (("now", checkout), ("ref", tree)):
            sides.append(Side(name, where))
        times = {s.name: {n: [] for n in s.ready["ready"]} for s in sides}
        for r in range(rounds):
            for s in (sides if r % 2 == 0 else sides[::-1]):
                for name, wall in s.round().items():
                    times[s.name][name].append(wall)
            common = [n for n in times["now"] if n in times["ref"]]
            echo(f"round {r + 1}/{rounds}: " + ", ".join(
                f"{n} {times['now'][n][-1] / times['ref'][n][-1]:.2f}" for n in common) + " (now / REF)")
    finally:
        for s in sides:
            s.close()
        _git(checkout, "worktree", "remove", "--force", str(tree))
        shutil.rmtree(tmp, ignore_errors=True)
        _git(checkout, "worktree", "prune")
    from benchmarks.side import derived_ratios
    data = {"ref": ref, "ref_commit": commit, "now_commit": head + (" with uncommitted changes" if dirty else ""),
            "rounds": rounds, "date": time.strftime("%Y-%m-%d %H:%M %Z"), "times": times,
            "derived": {k: derived_ratios(v) for k, v in times.items()},
            "rows": {s.name: s.ready["rows"] for s in sides}, "notes": {s.name: s.ready["notes"] for s in sides}}
    data["ratios_now_over_ref"] = {name: list(spread) for name, spread in ratio_rows(times["now"], times["ref"])}
    from benchmarks.compare import report
    return report(data, render(data), out, echo)
