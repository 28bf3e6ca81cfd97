"""The force-noise estimate on a hold that has not settled (not a test; docs/identify.md):
``python benchmarks/identify_noise.py [--seeds 3]``.

For hidden muscles (seeds 1000..) recorded with the thesis protocol and with the designed one
(configs/identify-protocol.toml), the force noise that
:func:`musclepipe.studies.identify.noise.force_noise` estimates from the late hold, over the true
one (1 % of the thesis clamp's Fmax), against the earlier estimator (a linear trend and fixed
harmonics, re-implemented here).  Also the nominal muscle's mean hold force at the release and
0.4 s before it, at the designed protocol's clamps.  Prints Markdown.
"""

from __future__ import annotations

import argparse

import numpy as np

from musclepipe.studies.identify import noise
from musclepipe.studies.identify.design import nominal_muscle
from musclepipe.studies.identify.protocol import from_config
from musclepipe.studies.identify.synthetic import hidden_muscle, isometric_force, protocol_trials, run_protocol, \
    thesis_trials


def linear_fixed(trials) -> float:
    """The estimator before the drift terms: a linear trend plus fixed harmonics of f."""
    sq, dof = 0.0, 0
    for t in trials:
        w = (t.time_s >= max(0.0, t.release_time_s - noise.LATE_HOLD_S)) & (t.time_s < t.release_time_s)
        ts, y = t.time_s[w], t.force_N[w]
        k_max = int(np.floor((0.5 / np.median(np.diff(ts)) - 1e-9) / t.frequency_hz))
        cols = [np.ones_like(ts), ts - ts.mean()]
        for k in range(1, k_max + 1):
            cols += [np.cos(2 * np.pi * k * t.frequency_hz * ts), np.sin(2 * np.pi * k * t.frequency_hz * ts)]
        A = np.column_stack(cols)
        r = y - A @ np.linalg.lstsq(A, y, rcond=None)[0]
        sq, dof = sq + float(r @ r), dof + y.size - A.shape[1]
    return float(np.sqrt(sq / dof))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--config", default="configs/identify-protocol.toml")
    args = ap.parse_args()
    m = nominal_muscle()
    design = from_config(args.config, lambda ce, r: isometric_force(m, ce, r))
    r = design.release_s
    print(f"| clamp (CE initial, mm) | nominal hold force {r - noise.LATE_HOLD_S:g} s (N) | at {r:g} s (N) |\n|---|---|---|")
    for ce in design.holds:
        fr = run_protocol(m, [0.0], ce, r, r, ("se_force_N",), refine=1)[0]
        t, f = fr["time_s"].to_numpy(), fr["se_force_N"].to_numpy()
        at = [f[(t >= a - 0.01) & (t < a)].mean() for a in (r - noise.LATE_HOLD_S, r)]  # one stimulus period
        print(f"| {ce * 1e3:g} | {at[0]:.2f} | {at[1]:.2f} |")
    print("\n| seed | protocol | true force noise (N) | estimate / true | linear trend, fixed harmonics / true |")
    print("|---|---|---|---|---|")
    for seed in range(1000, 1000 + args.seeds):
        for name in ("thesis", "designed"):
            rng = np.random.default_rng(seed)
            mm = hidden_muscle(rng)
            trials = thesis_trials(mm, rng) if name == "thesis" else protocol_trials(mm, design, rng)
            true = 0.01 * isometric_force(mm)
            print(f"| {seed} | {name} | {true:.4f} | {noise.force_noise(trials) / true:.4f} | "
                  f"{linear_fixed(trials) / true:.4f} |")


if __name__ == "__main__":
    main()
