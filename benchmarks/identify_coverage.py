"""The 20-seed coverage study of ``musclepipe identify`` (not a test): ``python benchmarks/identify_coverage.py [--seeds 20]``.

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

``--protocol designed`` records instead the protocol of ``--config`` (default
configs/identify-protocol.toml, written by ``musclepipe identify-design``) on
each hidden muscle: its clamps and record lengths, its loads as the same fractions of the
isometric force measured in each hold, the force noise 1 % of the isometric force at the
thesis's clamp (the same transducer as the thesis protocol's).  It also reports the filtered
velocities explored and the velocity span over which fv is identified (every node whose
interpolation interval meets the span identified).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from musclepipe.studies.identify import identify
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.synthetic import TRUTH_SUBSTEPS, hidden_muscle, protocol_trials, thesis_trials


def designed_protocol(path):
    from musclepipe.studies.identify.design import nominal_muscle
    from musclepipe.studies.identify.protocol import from_config
    from musclepipe.studies.identify.synthetic import isometric_force

    m = nominal_muscle()
    return from_config(path, lambda ce, r: isometric_force(m, ce, r))


def identified_span(nodes, identified):
    """The widest velocity span around 0 over which every node whose interpolation interval meets
    it is identified: (the lowest, the highest) identified node of the unbroken run through 0."""
    i0 = int(np.flatnonzero(nodes == 0)[0])
    lo = hi = i0
    while lo > 0 and identified[lo - 1]:
        lo -= 1
    while hi < nodes.size - 1 and identified[hi + 1]:
        hi += 1
    return float(nodes[lo]), float(nodes[hi])


def per_node(df: pd.DataFrame) -> None:
    """Per node: count, coverage, mean error/sd and its standard error; and over all nodes the mean
    of error/sd signed toward the thesis table (the prior's centre: > 0 means pulled toward it),
    the hidden truth redrawn from each row's seed."""
    from musclepipe.model.relations import THESIS_RELATIONS

    thesis = dict(zip(THESIS_RELATIONS.fv[100][0], np.array(THESIS_RELATIONS.fv[100][1])
                      / THESIS_RELATIONS.fv_factor(100, 0.0)))
    truth = {s: dict(zip(m.nodes, m.ratios)) for s in set(df.seed) for m in [hidden_muscle(np.random.default_rng(s))]}
    z = df.error / df.sd
    toward = z * np.sign([thesis[v] - truth[s][v] for s, v in zip(df.seed, df.velocity_cm_s)])
    print("\n| node (cm/s) | identified | covered | error/sd mean (se) |\n|---|---|---|---|")
    for v, g in df.assign(z=z).groupby("velocity_cm_s"):
        print(f"| {v:g} | {len(g)} | {g.covered.mean():.0%} | {g.z.mean():+.2f} ({g.z.std(ddof=1) / np.sqrt(len(g)):.2f}) |")
    print(f"\nerror/sd signed toward the thesis table, all identified nodes: {toward.mean():+.3f} "
          f"({toward.std(ddof=1) / np.sqrt(len(toward)):.3f})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first", type=int, default=1000)
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--refine", type=int, default=TRUTH_SUBSTEPS,
                    help="the data's RK4 steps in multiples of the simulator's own count (1: the data before the fix)")
    ap.add_argument("--protocol", choices=("thesis", "designed"), default="thesis")
    ap.add_argument("--config", default="configs/identify-protocol.toml", help="with --protocol designed")
    ap.add_argument("--from-csv", default=None, help="only print the per-node summary of a --csv file written before")
    args = ap.parse_args()
    if args.from_csv:
        return per_node(pd.read_csv(args.from_csv))
    design = designed_protocol(args.config) if args.protocol == "designed" else None
    rows, prow, rnr, far, spans, explored, t0 = [], [], [], 0, [], [], time.perf_counter()
    for seed in range(args.first, args.first + args.seeds):
        rng = np.random.default_rng(seed)
        muscle = hidden_muscle(rng)
        trials = (thesis_trials(muscle, rng, refine=args.refine) if design is None else
                  protocol_trials(muscle, design, rng, refine=args.refine))
        res = identify(trials, starts=args.starts, seed=seed)
        spans.append(identified_span(res.nodes, res.identified))
        explored.append(res.vf_range)
        rnr.append(res.ratio_to_noise)
        if design is None:  # the thesis protocol never reaches 22 cm/s: such a claim is a false one
            far += int(np.sum(res.identified & (np.abs(res.nodes) >= 22)))
        for v, r, sd, ok, t in zip(res.nodes, res.ratios, res.ratio_sd, res.identified, muscle.ratios):
            if ok and v != 0:
                rows.append({"seed": seed, "velocity_cm_s": v, "error": r - t, "sd": sd,
                             "covered": abs(r - t) <= Z95 * sd})
        for name, truth in muscle.parameters.items():
            est, sd, _ = res.parameters[name]
            prow.append(abs(est - truth) <= Z95 * sd)
        far += 0 if design is None else int(np.sum(res.identified & (res.nodes < res.vf_range[0])
                                                    | res.identified & (res.nodes > res.vf_range[1])))
        print(f"seed {seed}: residual/noise {res.ratio_to_noise:.4f}, explored {res.vf_range[0]:.3g} .. "
              f"{res.vf_range[1]:.3g} cm/s, fv identified {spans[-1][0]:g} .. {spans[-1][1]:g} cm/s, "
              f"{res.seconds:.0f} s", flush=True)
        if args.csv:  # after every seed: a long study cut short keeps what it measured
            pd.DataFrame(rows).to_csv(args.csv, index=False)
    df = pd.DataFrame(rows)
    print(f"\n| measure ({args.protocol} protocol, {args.seeds} seeds, {args.starts} starts) | value |\n|---|---|")
    print(f"| identified nodes (v != 0), all seeds | {len(df)} at {sorted(set(df.velocity_cm_s))} cm/s |")
    print(f"| rms error over identified nodes, in fv(0) | {np.sqrt(np.mean(df.error ** 2)):.2e} |")
    print(f"| largest error over identified nodes, in fv(0) | {np.max(np.abs(df.error)):.2e} |")
    print(f"| 95 % intervals covering the truth, identified nodes | {df.covered.mean():.1%} ({int(df.covered.sum())}/{len(df)}) |")
    print(f"| 95 % intervals covering the truth, free parameters | {np.mean(prow):.1%} ({int(np.sum(prow))}/{len(prow)}) |")
    z = df.error / df.sd
    print(f"| error / sd at identified nodes, mean (its standard error) and sd | {z.mean():+.2f} "
          f"({z.std(ddof=1) / np.sqrt(len(z)):.2f}), {z.std(ddof=1):.2f} |")
    if design is None:
        print(f"| nodes with abs(v) >= 22 cm/s claimed identified | {far} |")
    else:
        print(f"| nodes outside the explored velocities claimed identified | {far} |")
        lo = np.array([s[0] for s in spans])
        hi = np.array([s[1] for s in spans])
        ex = np.array(explored)
        print(f"| explored filtered velocity, min - max over seeds (cm/s) | low end {ex[:, 0].min():.3g} .. "
              f"{ex[:, 0].max():.3g}, high end {ex[:, 1].min():.3g} .. {ex[:, 1].max():.3g} |")
        print(f"| seeds exploring all of -20 .. +20 cm/s | {int(np.sum((ex[:, 0] <= -20) & (ex[:, 1] >= 20)))}"
              f"/{len(ex)} |")
        print(f"| fv identified over (unbroken run of identified nodes through 0), per seed | "
              f"{'; '.join(f'{a:g}..{b:g}' for a, b in spans)} |")
        print(f"| seeds with fv identified over -22 .. +22 (so over -20 .. +20) | {int(np.sum((lo <= -22) & (hi >= 22)))}"
              f"/{len(spans)} |")
        print(f"| seeds with fv identified over -11 .. +16.5 at least | {int(np.sum((lo <= -11) & (hi >= 16.5)))}"
              f"/{len(spans)} |")
    print(f"| residual/noise, min - max | {min(rnr):.4f} - {max(rnr):.4f} |")
    print(f"| wall time, all seeds | {time.perf_counter() - t0:.0f} s |")
    per_node(df)


if __name__ == "__main__":
    main()
