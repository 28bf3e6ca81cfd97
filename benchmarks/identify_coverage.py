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

``--cases`` runs data that depart from the model class, each on ``--protocols``:
``white`` (the above), ``ar0.5`` / ``ar0.8`` (AR(1) noise at 1 kHz, the same marginal sd),
``hill`` (a continuous Hill fv, :func:`~musclepipe.studies.identify.synthetic.hill_muscle`),
``sag`` (fv 0.2 % of fv(0) lower halfway between the thesis's nodes), ``off`` (k_SE x 1.4,
b x 0.6 of the thesis values: outside the default prior's +-25 %).  One row per case and
protocol: fits passing the fit check, identified nodes, their coverage and rms error (truth
read off the hidden fv at the reported velocities), the HAC / iid sd ratio, the parameters'
coverage, seconds.  ``--discretisation`` instead measures each case's noise-free data at the
default 4 x against 16 x the simulator's RK4 step count, in noise sd.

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
from musclepipe.studies.identify.forms import identify_forms
from musclepipe.studies.identify.synthetic import (TRUTH_SUBSTEPS, hidden_muscle, hill_muscle, off_prior,
                                                   protocol_trials, sagged, thesis_trials)

CASES = ("white", "ar0.5", "ar0.8", "hill", "sag", "off")


def case_muscle(case: str, rng):
    """The hidden muscle and the noise's AR(1) coefficient of a case (module doc)."""
    if case == "hill":
        return hill_muscle(rng)[0], 0.0
    m = hidden_muscle(rng)
    if case == "sag":
        m = sagged(m)
    elif case == "off":
        m = off_prior(m)
    return m, (float(case[2:]) if case.startswith("ar") else 0.0)


def case_trials(case, protocol, seed, refine=TRUTH_SUBSTEPS, noise=True, noise_scale=1.0, noise_seed=None):
    """A case's hidden muscle and its trials; ``noise_scale`` times the noise, drawn from
    ``noise_seed``'s stream if given (else the muscle's own, after it)."""
    rng = np.random.default_rng(seed)
    muscle, rho = case_muscle(case, rng)
    if noise_seed is not None:
        rng = np.random.default_rng(noise_seed)
    scale = noise_scale if noise else 0.0
    kw = dict(refine=refine, rho=rho, length_noise_mm=1e-3 * scale, force_noise_frac=0.01 * scale)
    trials = thesis_trials(muscle, rng, **kw) if protocol is None else protocol_trials(muscle, protocol, rng, **kw)
    return muscle, trials


def run_case(case, protocol, name, seeds, first, starts, fv_form, csv_rows, covariance="prewhitened",
             noise_scale=1.0, noise_seed_offset=0):
    """One case on one protocol: the row of the cases table."""
    ok = ids = cov = 0
    err2, ratios, pcov, t0 = [], [], [], time.perf_counter()
    for seed in range(first, first + seeds):
        muscle, trials = case_trials(case, protocol, seed, noise_scale=noise_scale,
                                     noise_seed=seed + noise_seed_offset if noise_seed_offset else None)
        res = identify_forms(trials, None, fv_form, starts=starts, seed=seed, covariance=covariance)
        ok += res.fits
        truth = muscle.ratio_at(res.fv.nodes)
        for v, r, sd, idf, t in zip(res.fv.nodes, res.fv.ratios, res.fv.sd, res.fv.identified, truth):
            if idf and v != 0:
                ids += 1
                cov += abs(r - t) <= Z95 * sd
                err2.append((r - t) ** 2)
                csv_rows.append({"case": case, "protocol": name, "seed": seed, "form": res.fv.form,
                                 "covariance": covariance, "velocity_cm_s": v, "error": r - t, "sd": sd, "covered": abs(r - t) <= Z95 * sd})
        nf = len(res.fitted.names) - len(res.outcome.prior.free) - 1
        d_hac, d_iid = np.diag(res.uncertainty.cov)[nf:], np.diag(res.uncertainty.cov_iid)[nf:]
        ratios.append(float(np.median(np.sqrt(d_hac / d_iid))))
        for f in res.outcome.prior.free:
            est, sd, _ = res.outcome.parameters[f.name]
            pcov.append(abs(est - muscle.parameters[f.name]) <= Z95 * sd)
        print(f"  {case} {name} seed {seed}: form {res.fv.form}, fit_ok {res.fits}, identified "
              f"{', '.join(f'{v:g}' for v in res.fv.nodes[res.fv.identified & (res.fv.nodes != 0)])}, "
              f"HAC/iid sd (parameters, median) {ratios[-1]:.2f}, "
              f"on bound {[k for k, v in res.outcome.on_bound.items() if v]}, "
              f"{res.fitted.seconds:.0f} s", flush=True)
    return {"case": case, "protocol": name, "seeds": seeds, "fit_ok": ok, "identified": ids,
            "coverage": cov / ids if ids else float("nan"), "rms": float(np.sqrt(np.mean(err2))) if err2 else float("nan"),
            "hac_iid": float(np.median(ratios)), "param_coverage": float(np.mean(pcov)),
            "seconds": time.perf_counter() - t0}


def discretisation(cases, protocols, first):
    """Noise-free data at 4 x and at 16 x the simulator's RK4 steps: their difference in noise sd
    (1 um, 1 % of the isometric force)."""
    from musclepipe.studies.identify.synthetic import isometric_force

    print("\n| case | protocol | rms length diff (noise sd) | max | rms force diff (noise sd) | max |\n|---|---|---|---|---|---|")
    for case in cases:
        for name, protocol in protocols:
            _, a = case_trials(case, protocol, first, TRUTH_SUBSTEPS, noise=False)
            muscle, b = case_trials(case, protocol, first, 4 * TRUTH_SUBSTEPS, noise=False)
            sf = 0.01 * isometric_force(muscle)
            dl = np.concatenate([x.length_mm - y.length_mm for x, y in zip(a, b)]) / 1e-3
            df = np.concatenate([x.force_N - y.force_N for x, y in zip(a, b)]) / sf
            print(f"| {case} | {name} | {np.sqrt(np.mean(dl ** 2)):.2e} | {np.max(np.abs(dl)):.2e} | "
                  f"{np.sqrt(np.mean(df ** 2)):.2e} | {np.max(np.abs(df)):.2e} |", flush=True)


def cases_figure(csv_paths, path) -> None:
    """error / sd of every identified node, per case and protocol, against +-1.96 (``--figure``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = pd.concat([pd.read_csv(p) for p in csv_paths], ignore_index=True)
    groups = list(df.groupby(["case", "protocol"], sort=False))
    fig, ax = plt.subplots(figsize=(1.1 * len(groups) + 2, 3.6))
    rng = np.random.default_rng(0)
    for i, ((case, proto), g) in enumerate(groups):
        z = (g.error / g.sd).to_numpy()
        ax.plot(i + rng.uniform(-0.15, 0.15, z.size), z, "o", ms=3, alpha=0.7, color="C0" if proto == "thesis" else "C1")
        ax.text(i, 4.3, f"{np.mean(np.abs(z) <= Z95):.0%}\nn={z.size}", ha="center", va="bottom", fontsize=7)
    ax.axhline(Z95, color="k", lw=0.7, ls="--")
    ax.axhline(-Z95, color="k", lw=0.7, ls="--")
    ax.set_xticks(range(len(groups)), [f"{c}\n{p}" for (c, p), _ in groups], fontsize=7)
    ax.set_ylim(-5, 5.6)
    ax.set_ylabel("error / sd, identified nodes")
    ax.set_title("identify on data off its model class: error in units of the reported sd (95 %: dashed)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cases_main(args) -> None:
    protocols = [(p, None if p == "thesis" else designed_protocol(args.config)) for p in args.protocols.split(",")]
    cases = args.cases.split(",")
    for c in cases:
        if c not in CASES:
            raise SystemExit(f"unknown case {c!r}; one of {', '.join(CASES)}")
    if args.discretisation:
        return discretisation(cases, protocols, args.first)
    rows, csv_rows = [], []
    for case in cases:
        for name, protocol in protocols:
            rows.append(run_case(case, protocol, name, args.seeds, args.first, args.starts, args.fv_form, csv_rows,
                                 args.covariance, args.noise_scale, args.noise_seed_offset))
            if args.csv:
                pd.DataFrame(csv_rows).to_csv(args.csv, index=False)
    print(f"\n| case | protocol | seeds | fit_ok | identified nodes (v != 0) | coverage (95 % CI) | rms error (fv(0)) | "
          f"HAC/iid sd, parameters | parameter coverage | seconds |\n|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        covered = int(round(r["coverage"] * r["identified"])) if r["identified"] else 0
        lo, hi = clopper_pearson(covered, r["identified"])
        print(f"| {r['case']} | {r['protocol']} | {r['seeds']} | {r['fit_ok']}/{r['seeds']} | {r['identified']} | "
              f"{covered}/{r['identified']} ({lo:.0%}-{hi:.0%}) | {r['rms']:.2e} | {r['hac_iid']:.2f} | "
              f"{r['param_coverage']:.1%} | {r['seconds']:.0f} |")




def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a coverage seen k times in n: what 20 seeds can
    say about it (scipy's binomtest)."""
    from scipy.stats import binomtest

    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(k, n).proportion_ci(level, method="exact")
    return float(ci.low), float(ci.high)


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
    ap.add_argument("--cases", default=None, help=f"comma-separated, of {', '.join(CASES)} (module doc)")
    ap.add_argument("--protocols", default="thesis,designed", help="with --cases: thesis, designed or both")
    ap.add_argument("--covariance", default="prewhitened", help="with --cases: prewhitened, hac or iid (identify's --covariance)")
    ap.add_argument("--fv-form", default=None, help="with --cases: table, hill, spline or auto (default table)")
    ap.add_argument("--discretisation", action="store_true", help="with --cases: the data's RK4 error only")
    ap.add_argument("--noise-scale", type=float, default=1.0, help="with --cases: the noise times this")
    ap.add_argument("--noise-seed-offset", type=int, default=0,
                    help="with --cases: each seed's noise drawn from seed + this (0: after its muscle, as by default)")
    ap.add_argument("--figure", default=None, help="write the error/sd figure of the --figure-from CSVs (--csv of --cases runs)")
    ap.add_argument("--figure-from", nargs="*", default=(), help="with --figure")
    args = ap.parse_args()
    if args.figure:
        return cases_figure(args.figure_from, args.figure)
    if args.cases:
        return cases_main(args)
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
        spans.append(identified_span(res.fv.nodes, res.fv.identified))
        explored.append(res.fv.explored)
        rnr.append(res.check.ratio_to_noise)
        if design is None:  # the thesis protocol never reaches 22 cm/s: such a claim is a false one
            far += int(np.sum(res.fv.identified & (np.abs(res.fv.nodes) >= 22)))
        for v, r, sd, ok, t in zip(res.fv.nodes, res.fv.ratios, res.fv.sd, res.fv.identified, muscle.ratios):
            if ok and v != 0:
                rows.append({"seed": seed, "velocity_cm_s": v, "error": r - t, "sd": sd,
                             "covered": abs(r - t) <= Z95 * sd})
        for name, truth in muscle.parameters.items():
            est, sd, _ = res.outcome.parameters[name]
            prow.append(abs(est - truth) <= Z95 * sd)
        far += 0 if design is None else int(np.sum(res.fv.identified & (res.fv.nodes < res.fv.explored[0])
                                                    | res.fv.identified & (res.fv.nodes > res.fv.explored[1])))
        print(f"seed {seed}: residual/noise {res.check.ratio_to_noise:.4f}, explored {res.fv.explored[0]:.3g} .. "
              f"{res.fv.explored[1]:.3g} cm/s, fv identified {spans[-1][0]:g} .. {spans[-1][1]:g} cm/s, "
              f"{res.fitted.seconds:.0f} s", flush=True)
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
