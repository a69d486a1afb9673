"""The paper's observations (Sec. V-A to V-C) as measured checks on a suite's runs: `observations.md`.

Each observation is computed from the runs themselves (their metrics and time series), over every
noise seed of a cell, and judged against the spread: "a < b" holds only where the mean of a plus its
standard deviation stays below the mean of b minus its standard deviation (the one-sigma intervals do
not overlap); where they overlap the verdict is "within the spread", neither held nor refuted.

The S-curve phases (usmforce.plant.reference): with tau = ((t - t_start) mod T) / T, T = 1/frequency,
rise [0, 1/4), plateau [1/4, 1/2), fall [1/2, 3/4), low hold [3/4, 1).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from usmforce.experiments import paper
from usmforce.experiments.metrics import window_mask
from usmforce.files import read_csv
from usmforce.reports.tables import markdown_table

PHASES = ("rise", "plateau", "fall", "low hold")
PAPER_LAWS = ("BCITSMC", "ITSMC", "SMCC", "PIDC")
HOLDS, FAILS, OPEN = "holds", "does not hold", "within the spread"
UNMEASURABLE = "not measurable"   # the suite's runs cannot decide it (a claim about every frequency, fewer run)


def _every_frequency(freqs, measured: str, verdict: str) -> tuple:
    """(measured, verdict) of a claim about every frequency of the paper's tables: not measurable on a suite that
    runs only some of them (one frequency cannot show "at every frequency")."""
    missing = [f for f in paper.FREQUENCIES if f not in freqs]
    if not missing:
        return measured, verdict
    ran = ", ".join(f"{f:g}" for f in freqs) or "none"
    return f"{measured} (run at {ran} Hz only, not at {', '.join(f'{f:g}' for f in missing)} Hz)", UNMEASURABLE


def phase(t, frequency: float, t_start: float = 0.0):
    """The S-curve phase index (0 rise, 1 plateau, 2 fall, 3 low hold) at times t."""
    tau = np.mod(np.asarray(t, dtype=float) - t_start, 1.0 / frequency) * frequency
    return np.minimum((tau * 4.0).astype(int), 3)


def largest_error_phase(t, f, f_ref, window, frequency: float, t_start: float = 0.0) -> str:
    """The phase of the S-curve in which |f - f_ref| is largest inside the window."""
    w = window_mask(t, window)
    k = int(np.argmax(np.abs(f[w] - f_ref[w])))
    return PHASES[int(phase(t[w][k], frequency, t_start))]


def plateau_amplitude(t, f, window, frequency: float, t_start: float = 0.0) -> float | None:
    """The force step the loop achieves: the mean of f over the second half of every plateau minus its mean
    over the second half of every low hold (where a loop has settled, if it settles), inside the window;
    None when the window holds no such plateau part or no such low-hold part (a short run)."""
    w = window_mask(t, window)
    tau = np.mod(t[w] - t_start, 1.0 / frequency) * frequency
    high = (tau >= 0.375) & (tau < 0.5)
    low = tau >= 0.875
    if not high.any() or not low.any():
        return None
    return float(np.mean(f[w][high]) - np.mean(f[w][low]))


def stats(values) -> tuple:
    """(mean, sample standard deviation; 0 for one value)."""
    v = [float(x) for x in values]
    mean = sum(v) / len(v)
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return mean, sd


def less(a, b) -> str:
    """Is a < b beyond the spread? a, b: values over the seeds. HOLDS, FAILS (b < a beyond the spread) or OPEN."""
    (ma, sa), (mb, sb) = stats(a), stats(b)
    if ma + sa < mb - sb:
        return HOLDS
    if mb + sb < ma - sa:
        return FAILS
    return OPEN


def all_of(verdicts) -> str:
    verdicts = list(verdicts)
    if all(v == HOLDS for v in verdicts):
        return HOLDS
    return FAILS if any(v == FAILS for v in verdicts) else OPEN


def _mn(values) -> str:
    m, s = stats(values)
    return f"{m * 1e3:.2f}±{s * 1e3:.2f}"


class Cells:
    """The suite's finished runs grouped by (paper table, row label, master order, frequency): the seeds of a cell."""

    def __init__(self, suite_dir: Path, rows):
        self.dir = Path(suite_dir)
        self.cells = {}
        for _, table, run_id, row, sc, metrics, err in rows:
            if metrics is None or table not in ("table1", "table2", "table3"):
                continue
            label = row if row is not None else _layers_label(sc)
            freq = sc.overrides.get("reference", {}).get("frequency", 0.5)
            self.cells.setdefault((table, label, sc.mode, freq), []).append((run_id, sc, metrics))

    def get(self, table, label, mode, freq):
        return self.cells.get((table, label, mode, freq), [])

    def metric(self, table, label, mode, freq, name="e_rms"):
        return [m["measured"][name] for _, _, m in self.get(table, label, mode, freq)]

    def series(self, run_id: str, force: str = "plant.f"):
        """(time, the force `force`, f_ref) of a run, from its timeseries.csv."""
        names, data = read_csv(self.dir / run_id / "timeseries.csv")
        return data[:, 0], data[:, names.index(force)], data[:, names.index("reference.f_ref")]

    def modes(self):
        return sorted({k[2] for k in self.cells}, key=lambda m: (m != "gauss-seidel", m))

    def frequencies(self, table):
        return sorted({k[3] for k in self.cells if k[0] == table})


def _layers_label(sc) -> str:
    """A Table III run without a row label: its membrane parameter set's layers, as paper.LAYERS names them."""
    for name in sc.parameter_sets.get("plant", []):
        found = re.fullmatch(r"membrane_(\d)layer", Path(name).stem)
        if found and 1 <= int(found.group(1)) <= len(paper.LAYERS):
            return paper.LAYERS[int(found.group(1)) - 1]
    return "?"


def _phase_counts(cells: Cells, label, freq, mode="gauss-seidel") -> dict:
    counts = {}
    for run_id, sc, m in cells.get("table2", label, mode, freq):
        t, f, r = cells.series(run_id)
        ref = sc.overrides.get("reference", {})
        ph = largest_error_phase(t, f, r, m["window"], freq, ref.get("t_start", 0.0))
        counts[ph] = counts.get(ph, 0) + 1
    return counts


def majority(counts: dict, phases) -> str:
    """HOLDS if more than half of the runs have their largest error in `phases`, FAILS if fewer, else OPEN."""
    k, n = sum(counts.get(ph, 0) for ph in phases), sum(counts.values())
    return HOLDS if 2 * k > n else (FAILS if 2 * k < n else OPEN)


def _counts_text(counts: dict) -> str:
    n = sum(counts.values())
    return ", ".join(f"{ph} {k}/{n}" for ph, k in sorted(counts.items(), key=lambda kv: -kv[1]))


def observe(cells: Cells) -> list:
    """[(observation, paper, measured, verdict)] for the observations the suite's runs allow."""
    out = []
    laws = [law for law in PAPER_LAWS if cells.metric("table2", law, "gauss-seidel", 0.5)]
    freqs = cells.frequencies("table2")
    if len(laws) == 4:
        for mode in cells.modes():
            rank = []
            for fq in freqs:
                e = {law: cells.metric("table2", law, mode, fq) for law in laws}
                rank.append(all_of([less(e["BCITSMC"], e["ITSMC"]), less(e["ITSMC"], e["SMCC"]),
                                    less(e["ITSMC"], e["PIDC"])]))
            measured = "; ".join(f"{fq:g} Hz: " + " < ".join(
                f"{law} {_mn(cells.metric('table2', law, mode, fq))}"
                for law in sorted(laws, key=lambda lw: stats(cells.metric("table2", lw, mode, fq))[0])) for fq in freqs)
            out.append((f"Table II ranking in e_rms, {mode}: BCITSMC < ITSMC < SMCC, PIDC at every frequency",
                        "1.6 < 2.7 < 5.9, 6.3 / 1.6 < 2.7 < 5.3, 7.1 / 1.7 < 3.4 < 8.9, 10.8 mN",
                        *_every_frequency(freqs, measured, all_of(rank))))
        ratios = [stats(cells.metric("table2", "ITSMC", "gauss-seidel", fq))[0]
                  / stats(cells.metric("table2", "BCITSMC", "gauss-seidel", fq))[0] for fq in freqs]
        out.append(("ITSMC's e_rms over BCITSMC's between 1.35 and 3 at every frequency (gauss-seidel)",
                    "1.69 / 1.69 / 2.0", *_every_frequency(freqs, " / ".join(f"{r:.2f}" for r in ratios),
                                                           HOLDS if all(1.35 <= r <= 3.0 for r in ratios) else FAILS)))
    if "PIDC" in laws and 0.25 in freqs:
        counts = _phase_counts(cells, "PIDC", 0.25)
        out.append(("PIDC's largest error during the rise (0.25 Hz, gauss-seidel)", "rise (\"limited position bandwidth\")",
                    _counts_text(counts), majority(counts, ("rise",))))
    if "SMCC" in laws and freqs:
        counts = {}
        for fq in freqs:
            for ph, k in _phase_counts(cells, "SMCC", fq).items():
                counts[ph] = counts.get(ph, 0) + k
        out.append(("SMCC's largest error at the rise or the fall (every frequency, gauss-seidel)",
                    "rise or fall (\"the impact of friction is significant\")",
                    *_every_frequency(freqs, _counts_text(counts), majority(counts, ("rise", "fall")))))
    if "PIDC" in laws and 1.0 in freqs:
        amps = []
        for run_id, sc, m in cells.get("table2", "PIDC", "gauss-seidel", 1.0):
            t, f, _ = cells.series(run_id)
            amps.append(plateau_amplitude(t, f, m["window"], 1.0, sc.overrides.get("reference", {}).get("t_start", 0.0)))
        amplitude = cells.get("table2", "PIDC", "gauss-seidel", 1.0)[0][1].overrides.get("reference", {}).get("amplitude", 0.1)
        amps = [a for a in amps if a is not None]
        if amps:
            mean, sd = stats(amps)
            out.append(("PIDC at 1 Hz falls short of the 0.1 N step on the plateau (more than 5 % short)",
                        "0.088 N", f"{mean:.4f}±{sd:.4f} N",
                        HOLDS if mean + sd < 0.95 * amplitude else (FAILS if mean - sd > 0.95 * amplitude else OPEN)))
        else:
            out.append(("PIDC at 1 Hz falls short of the 0.1 N step on the plateau (more than 5 % short)",
                        "0.088 N", "the metrics window holds no plateau and low hold", UNMEASURABLE))
        e1 = {law: cells.metric("table2", law, "gauss-seidel", 1.0) for law in laws}
        out.append(("PIDC has the largest e_rms at 1 Hz (gauss-seidel)", "10.8 mN, the largest",
                    ", ".join(f"{law} {_mn(e1[law])}" for law in laws),
                    all_of(less(e1[law], e1["PIDC"]) for law in laws if law != "PIDC")))
    if laws and 0.25 in freqs and 1.0 in freqs:
        grow = {law: less(cells.metric("table2", law, "gauss-seidel", 0.25), cells.metric("table2", law, "gauss-seidel", 1.0))
                for law in laws}
        out.append(("every law's e_rms grows from 0.25 to 1 Hz (gauss-seidel)",
                    "PIDC 6.3 -> 10.8, SMCC 5.9 -> 8.9, ITSMC 2.7 -> 3.4, BCITSMC 1.6 -> 1.7 mN",
                    ", ".join(f"{law} {_mn(cells.metric('table2', law, 'gauss-seidel', 0.25))} -> "
                              f"{_mn(cells.metric('table2', law, 'gauss-seidel', 1.0))} ({grow[law]})" for law in laws),
                    all_of(grow.values())))
    t1 = cells.frequencies("table1")
    if t1 and cells.metric("table1", paper.KI_0, "gauss-seidel", t1[0]):
        v = [less(cells.metric("table1", paper.KI_0, "gauss-seidel", fq),
                  cells.metric("table1", paper.WITH_KI, "gauss-seidel", fq)) for fq in t1]
        out.append(("Table I: k_i = 0 gives a lower e_rms than k_i = 3947.61 at every frequency (gauss-seidel)",
                    "1.6 < 2.3, 1.6 < 3.3, 1.7 < 3.9 mN",
                    *_every_frequency(t1, " / ".join(f"{_mn(cells.metric('table1', paper.KI_0, 'gauss-seidel', fq))} vs "
                               f"{_mn(cells.metric('table1', paper.WITH_KI, 'gauss-seidel', fq))}" for fq in t1), all_of(v))))
    layers = [lab for lab in paper.LAYERS if cells.metric("table3", lab, "gauss-seidel", 0.5)]
    if len(layers) == 3:
        for name in ("e_rms", "e_max"):
            vals = [cells.metric("table3", lab, "gauss-seidel", 0.5, name) for lab in layers]
            out.append((f"Table III: BCITSMC's {name} grows with the number of layers, 1 < 2 < 3 (gauss-seidel)",
                        "grows slightly (values lost)", " / ".join(_mn(v) for v in vals),
                        all_of([less(vals[0], vals[1]), less(vals[1], vals[2])])))
    return out


def composition(cells: Cells, freq: float = 0.5, mode: str = "gauss-seidel") -> list:
    """What each law's Table II error is made of, at one frequency: [(law, measured e_rms, true-force e_rms,
    mean error, the rest)] as mean±sd over the seeds, in mN. The measured error is the true force's error plus
    the sensor noise the loop does not feed back; the mean error is the static offset (k_i's, (14)); the rest,
    sqrt(true e_rms^2 - mean^2), is the tracking error proper."""
    out = []
    for law in PAPER_LAWS:
        runs = cells.get("table2", law, mode, freq)
        if not runs:
            continue
        offset, rest = [], []
        for run_id, _, m in runs:
            t, f_true, f_ref = cells.series(run_id, "plant.f_true")
            w = window_mask(t, m["window"])
            e = f_true[w] - f_ref[w]
            offset.append(float(np.mean(e)))
            rest.append(float(np.sqrt(max(np.mean(e ** 2) - np.mean(e) ** 2, 0.0))))
        out.append((law, _mn([m["measured"]["e_rms"] for _, _, m in runs]), _mn([m["true"]["e_rms"] for _, _, m in runs]),
                    _mn(offset), _mn(rest)))
    return out


def render(observations, parts=()) -> str:
    head = ["observation", "paper", "measured (mean±sd over the seeds, mN unless stated)", "verdict"]
    held = sum(1 for *_, v in observations if v == HOLDS)
    unmeasurable = any(v == UNMEASURABLE for *_, v in observations)
    lines = ["### The paper's observations, measured", "",
             f"{held} of {len(observations)} hold. \"holds\": beyond the spread (the mean±sd intervals do not "
             "overlap); \"within the spread\": not decided by these runs."
             + (" \"not measurable\": these runs cannot show it (e.g. a claim about every frequency, fewer run)."
                if unmeasurable else ""), ""]
    lines += markdown_table(head, [list(o) for o in observations])
    if parts:
        lines += ["", "What the errors are made of (Table II, 0.5 Hz, gauss-seidel, mean±sd over the seeds, mN): the "
                  "measured error holds the sensor noise; the true force's error is its mean (the static offset) "
                  "and the tracking error around it.", ""]
        lines += markdown_table(["law", "e_rms measured", "e_rms true force", "mean error (offset)",
                                 "tracking error (true, offset removed)"], [list(p) for p in parts])
    return "\n".join(lines) + "\n"
