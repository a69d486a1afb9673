"""Load the paper's scenario, change a gain, run, look at the result (usmforce's Python API).

    .venv/bin/python examples/change_a_gain.py [OUT_FOLDER]

Runs the paper's base scenario (BCITSMC, 0.5 Hz S-curve, one membrane layer) for 4 s with the
default gains and with k_1 = 0.2, prints both errors, writes a figure of the changed run (and,
if pandas is installed, the first rows of its DataFrame). The tests run this script.
"""
import sys
import tempfile
from pathlib import Path

import usmforce

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="usmforce_example_"))
out.mkdir(parents=True, exist_ok=True)

nominal = usmforce.simulate("paper/base", stop_time=4)                          # window: 2 .. 4 s
changed = usmforce.simulate("paper/base", changes={"controller.k_1": 0.2}, stop_time=4)
for label, r in (("nominal", nominal), ("k_1 = 0.2", changed)):
    m = r.metrics["measured"]
    print(f"{label:10s} e_rms {m['e_rms'] * 1e3:.3g} mN, e_max {m['e_max'] * 1e3:.3g} mN "
          f"over {r.scenario.metrics_window[0]:g}..{r.scenario.metrics_window[1]:g} s")

figure = changed.plot(out / "k1_0.2.png")
print(f"figure: {figure}")

try:
    df = changed.to_pandas()
except ImportError as exc:  # pandas is optional
    print(f"no DataFrame: {exc}")
else:
    print(df[["reference.f_ref", "plant.f", "controller.u"]].head())
    print("units:", df.attrs["units"])
