"""How long the finer RK4 steps after each stimulus must last (not a test):
`python benchmarks/fine_window.py`.

For each window (in time constants of the fast Body1-Body2 damper mode, see
:func:`musclepipe.numerics.solve.fine_window`) and step ratio, the worst relative difference of the
saturation and ending points from the refined limit (16 RK4 steps per interval) over 13
model/frequency/load cases, and the RK4 steps per sample interval that costs at 100 Hz.
Prints a Markdown table.
"""

from __future__ import annotations

import math

import musclepipe as mp
from musclepipe.numerics import solve

CASES = [(1, 60, 0.0), (4, 100, 5.0), (5, 40, 0.0), (9, 60, 2.0), (7, 40, 10.0), (1, 100, 0.0), (3, 100, 2.0),
         (6, 80, 3.0), (8, 100, 4.0), (9, 100, 6.0), (2, 60, 1.0), (4, 20, 0.0), (5, 100, 0.0)]
SETTINGS = [(4, 10.0), (4, 5.0), (4, 3.0), (3, 5.0), (2, 10.0), (1, 0.0)]


def main() -> None:
    refs = {c: mp.simulate(*c, substeps=16) for c in CASES}
    thesis = dict(mp.resolve({}))
    tau = thesis["muscle_mass"] / (4.0 * thesis["pe_damping"])
    print("| finer steps | window (time constants) | worst difference from the refined limit | worst case |"
          " RK4 steps per interval at 100 Hz |\n|---|---|---|---|---|")
    saved = solve.FINE_FACTOR, solve.FINE_WINDOW_TAUS
    try:
        for factor, taus in SETTINGS:
            solve.FINE_FACTOR, solve.FINE_WINDOW_TAUS = factor, taus
            worst, where = 0.0, None
            for c in CASES:
                d = mp.simulate(*c)
                e = max(abs(q(d) / q(refs[c]) - 1.0) for q in (mp.saturation_point, mp.ending_point))
                if e > worst:
                    worst, where = e, c
            window = max(1, math.ceil(taus * tau / thesis["filter_period"])) if taus > 0 else 0
            steps = 1.0 + window * (factor - 1) / 100.0
            print(f"| {factor}x | {taus:g} | {worst:.2e} | Model {where[0]}, {where[1]} Hz, {where[2]} N | {steps:.2f} |")
    finally:
        solve.FINE_FACTOR, solve.FINE_WINDOW_TAUS = saved


if __name__ == "__main__":
    main()
