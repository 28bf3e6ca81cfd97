"""The 20-seed study of issue 13 item 3 (not a test): ``python benchmarks/identify_coverage.py [--seeds 20]``.

Each seed draws a hidden muscle (:func:`musclepipe.studies.identify.synthetic.hidden_muscle`: fv
>= 5 % off the thesis table, k_SE, b, k_PE, muscle mass x U(0.8, 1.2), load mass x U(0.95,
1.05)), records the thesis protocol at 100 Hz on it (held at 50 mm, released at 1 s, seven loads
0.05-0.95 of the measured isometric force, 1 um and 1 % Fmax noise, 1 kHz off the solver's grid)
and identifies it from those arrays alone.  Reports, over identified nodes other than v = 0
(fv/fv(0) = 1 there by definition): rms error in fv(0), the fraction of 95 % intervals that cover
the truth, the same for the free parameters; nodes |v| >= 22 cm/s claimed identified (must be 0)
and the residual-to-noise ratios.  The data are integrated 4 x finer than the simulator's own
RK4 step count (``--refine``, :data:`~musclepipe.studies.identify.synthetic.TRUTH_SUBSTEPS`).
Prints Markdown; ``--csv PATH`` keeps the per-node rows.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from musclepipe.studies.identify import identify
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.synthetic import TRUTH_SUBSTEPS, hidden_muscle, thesis_trials


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first", type=int, default=1000)
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--refine", type=int, default=TRUTH_SUBSTEPS,
                    help="the data's RK4 steps in multiples of the simulator's own count (1: the data before the fix)")
    args = ap.parse_args()
    rows, prow, rnr, far, t0 = [], [], [], 0, time.perf_counter()
    for seed in range(args.first, args.first + args.seeds):
        rng = np.random.default_rng(seed)
        muscle = hidden_muscle(rng)
        res = identify(thesis_trials(muscle, rng, refine=args.refine), starts=args.starts, seed=seed)
        rnr.append(res.ratio_to_noise)
        far += int(np.sum(res.identified & (np.abs(res.nodes) >= 22)))
        for v, r, sd, ok, t in zip(res.nodes, res.ratios, res.ratio_sd, res.identified, muscle.ratios):
            if ok and v != 0:
                rows.append({"seed": seed, "velocity_cm_s": v, "error": r - t, "sd": sd,
                             "covered": abs(r - t) <= Z95 * sd})
        for name, truth in muscle.parameters.items():
            est, sd, _ = res.parameters[name]
            prow.append(abs(est - truth) <= Z95 * sd)
        print(f"seed {seed}: residual/noise {res.ratio_to_noise:.4f}, explored {res.vf_range[0]:.3g} .. "
              f"{res.vf_range[1]:.3g} cm/s, {res.seconds:.0f} s", flush=True)
        if args.csv:  # after every seed: a long study cut short keeps what it measured
            pd.DataFrame(rows).to_csv(args.csv, index=False)
    df = pd.DataFrame(rows)
    print(f"\n| measure ({args.seeds} seeds, {args.starts} starts) | value |\n|---|---|")
    print(f"| identified nodes (v != 0), all seeds | {len(df)} at {sorted(set(df.velocity_cm_s))} cm/s |")
    print(f"| rms error over identified nodes, in fv(0) | {np.sqrt(np.mean(df.error ** 2)):.2e} |")
    print(f"| largest error over identified nodes, in fv(0) | {np.max(np.abs(df.error)):.2e} |")
    print(f"| 95 % intervals covering the truth, identified nodes | {df.covered.mean():.1%} ({int(df.covered.sum())}/{len(df)}) |")
    print(f"| 95 % intervals covering the truth, free parameters | {np.mean(prow):.1%} ({int(np.sum(prow))}/{len(prow)}) |")
    z = df.error / df.sd
    print(f"| error / sd at identified nodes, mean (its standard error) and sd | {z.mean():+.2f} "
          f"({z.std(ddof=1) / np.sqrt(len(z)):.2f}), {z.std(ddof=1):.2f} |")
    print(f"| nodes with abs(v) >= 22 cm/s claimed identified | {far} |")
    print(f"| residual/noise, min - max | {min(rnr):.4f} - {max(rnr):.4f} |")
    print(f"| wall time, all seeds | {time.perf_counter() - t0:.0f} s |")


if __name__ == "__main__":
    main()
