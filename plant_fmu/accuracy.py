"""Inner-step accuracy of the plant integrator: `python -m plant_fmu.accuracy`.

Drives the core with all effects on (friction, hysteresis, disturbance) through stick-slip,
contact and free motion, with the input held over 1 ms steps, for several inner steps h_max,
and prints the largest deviation of x and f_e on the 1 ms grid from a reference run with
h_max = 1 us. The chosen default h_max and the error it achieves are stated in docs/plant.md.
"""
from __future__ import annotations

import math
import sys

from .stage import USMStage


def excitation(t: float) -> float:
    """Drive [V]: slow swing through the dead zone, a fast dither, and a retraction out of contact."""
    u = 0.8 + 0.9 * math.sin(2 * math.pi * 0.5 * t) + 0.4 * math.sin(2 * math.pi * 13.0 * t)
    return -3.0 if 1.2 < t < 1.3 else u


def trajectory(h_max: float, stop: float = 2.0, H: float = 1e-3):
    # the retraction goes beyond the stage's 19 mm travel: widened, the integrator is what is measured
    st = USMStage({"h_max": h_max, "f_noise": 0.0, "x_resolution": 0.0, "x_min": -0.1, "x_max": 0.1})
    xs, fs = [], []
    for k in range(int(round(stop / H))):
        st.step(k * H, H, excitation(k * H))
        xs.append(st.x_true)
        fs.append(st.f_true)
    return xs, fs


def main() -> int:
    x_ref, f_ref = trajectory(1e-6)
    x_span = max(x_ref) - min(x_ref)
    print(f"reference h_max = 1e-06 s; x span {x_span * 1e3:.3f} mm, max f_e {max(f_ref):.4f} N")
    print(f"{'h_max [s]':>10} {'max |dx| [m]':>14} {'max |df| [N]':>14}")
    for h in (1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5):
        xs, fs = trajectory(h)
        dx = max(abs(a - b) for a, b in zip(xs, x_ref))
        df = max(abs(a - b) for a, b in zip(fs, f_ref))
        print(f"{h:>10.0e} {dx:>14.3e} {df:>14.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
