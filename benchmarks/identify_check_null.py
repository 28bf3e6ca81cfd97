"""The fit check's false alarms on noise alone (not a test): ``python benchmarks/identify_check_null.py [--rho 0 0.5 0.8 0.95] [--draws 2000]``.

A right model's residuals are its noise, so the check (:func:`musclepipe.studies.identify.residuals.check_channel`,
its levels and correlation from :func:`musclepipe.studies.identify.noise.ar1_reml`) is run on
stationary AR(1) noise in the thesis protocol's layout: 7 trials; the length's 1,000 hold
samples about their mean and the force's 400 late-hold samples about a cubic trend and the
modulated harmonics of 100 Hz at 1 kHz are the noise samples; the next 200 (length) and the 800
before the late hold (force) are the test samples.  Prints, per rho, each statistic's mean and
sd (0 and 1 for a standard normal) and the fraction above 2.33, 3.09 and the check's level
(:data:`~musclepipe.studies.identify.residuals.Z_MISFIT`), and the fraction of draws failing it.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.signal import lfilter

from musclepipe.studies.identify import noise
from musclepipe.studies.identify import residuals as rs

TRIALS = 7
HOLD_T = 0.6 + np.arange(400) / 1000 + 3.5e-4


def ar1(rng, rho, n):
    e = rng.standard_normal(n) * np.sqrt(1 - rho * rho)
    e[0] = rng.standard_normal()
    return lfilter([1.0], [1.0, -rho], e)


def draw(rng, rho, A):
    Ls = [ar1(rng, rho, 1200) for _ in range(TRIALS)]
    Fs = [ar1(rng, rho, 1200) for _ in range(TRIALS)]
    ln = noise.ar1_reml([(s[:1000], np.ones((1000, 1))) for s in Ls])
    fn = noise.ar1_reml([(s[800:], A) for s in Fs])
    cl = rs.check_channel("length", [s[1000:] / ln.sd for s in Ls], ln.rho, ln.dof, 1000.0, ln.dof)
    cf = rs.check_channel("force", [s[:800] / fn.sd for s in Fs], fn.rho, fn.dof, 1000.0, fn.dof)
    return cl.z_variance, cl.z_low_frequency, cf.z_variance, cf.z_low_frequency


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rho", type=float, nargs="+", default=[0.0, 0.5, 0.8, 0.95])
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    A = noise._periodic_design(HOLD_T, 100.0)
    print("| rho | draws | z mean (length var, length lf, force var, force lf) | z sd | > 2.33 | > 3.09 "
          f"| > {rs.Z_MISFIT:.2f} | draws failing the check |\n|---|---|---|---|---|---|---|---|")
    for rho in args.rho:
        rng = np.random.default_rng([args.seed, int(round(rho * 1000))])
        z = np.array([draw(rng, rho, A) for _ in range(args.draws)])
        f = lambda a: " / ".join(f"{v:.3f}" for v in a)  # noqa: E731
        fails = int(np.sum((z > rs.Z_MISFIT).any(axis=1)))
        print(f"| {rho:g} | {args.draws} | {f(z.mean(0))} | {f(z.std(0))} | {f(np.mean(z > 2.326, 0))} | "
              f"{f(np.mean(z > 3.090, 0))} | {f(np.mean(z > rs.Z_MISFIT, 0))} | {fails} ({fails / args.draws:.2%}) |",
              flush=True)


if __name__ == "__main__":
    main()
