"""Sampling designs and their analysis, with SALib; independent of what is evaluated.

* :func:`sample`: Saltelli's extension of Sobol' sequences (``SALib.sample.sobol``; N*(2D+2)
  points with second-order indices, N*(D+2) without) or Morris trajectories
  (``SALib.sample.morris``; r*(D+1) points), uniform on each parameter's [low, high].
* :func:`analyze`: one output's values at those points -> first-order and total Sobol'
  indices S1, ST (and S2) with bootstrap confidence intervals (``SALib.analyze.sobol``), or
  Morris's mu*, its interval, and sigma (``SALib.analyze.morris``).

A point whose value is not finite (a diverged run, a quantity the run could not measure) cannot
enter the estimators, which need complete blocks of the design: the whole block it belongs to
(Sobol: the 2D+2 or D+2 points of one base sample; Morris: its trajectory) is left out, and the
number of blocks used is returned with the indices, so a caller reports it instead of folding a
NaN in silently.  The estimators stay unbiased only if the left-out blocks are a random subset,
which a failure that depends on the parameters is not: the caller says how many were dropped.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from musclepipe.errors import InputError

#: confidence level of every interval (SALib's default)
CONF_LEVEL = 0.95
#: bootstrap resamples of every interval: SALib's default; 1,000 costs ten times the analysis
#: for intervals whose width differs by a few per cent
RESAMPLES = 100


@dataclass(frozen=True)
class Design:
    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    method: str  # "sobol" | "morris"
    samples: int
    second_order: bool = True
    levels: int = 4
    seed: int = 0

    @property
    def problem(self) -> dict:
        return {"num_vars": len(self.names), "names": list(self.names), "bounds": [list(b) for b in self.bounds]}

    @property
    def block(self) -> int:
        """Points per block: one base sample (Sobol) or one trajectory (Morris)."""
        d = len(self.names)
        if self.method == "morris":
            return d + 1
        return 2 * d + 2 if self.second_order else d + 2


def sample(design: Design) -> np.ndarray:
    """The design's points, one row each, columns in ``design.names`` order."""
    if design.method == "sobol":
        from SALib.sample import sobol

        return sobol.sample(design.problem, design.samples, calc_second_order=design.second_order,
                            scramble=True, seed=design.seed)
    if design.method == "morris":
        from SALib.sample import morris

        return morris.sample(design.problem, design.samples, num_levels=design.levels, seed=design.seed)
    raise InputError(f"unknown method {design.method!r} (sobol or morris)")


def complete_blocks(design: Design, y: np.ndarray) -> np.ndarray:
    """A mask over the blocks of ``y``: True where every point of the block is finite."""
    y = np.asarray(y, dtype=float)
    if y.size % design.block:
        raise InputError(f"{y.size} values do not fill blocks of {design.block} points")
    return np.isfinite(y.reshape(-1, design.block)).all(axis=1)


@dataclass
class Indices:
    """One output's indices: ``rows`` (one per parameter), ``s2`` (pairs, Sobol with S2),
    the blocks used and left out."""

    rows: list[dict]
    s2: list[dict]
    blocks_used: int
    blocks_dropped: int
    #: Sobol: sum of the S1 (1 - it: the share of the variance in interactions) and its 95 %
    #: interval, from the same bootstrap resamples as each S1's (the S1 share their samples, so
    #: the sum's interval is not the sum of theirs)
    sum_s1: float = float("nan")
    sum_s1_conf: float = float("nan")


def analyze(design: Design, x: np.ndarray, y: np.ndarray) -> Indices:
    """The indices of one output ``y`` (one value per row of ``x``, the design's points)."""
    keep = complete_blocks(design, y)
    used, dropped = int(keep.sum()), int((~keep).sum())
    names = list(design.names)
    if used < 2:  # nothing to estimate from
        rows = [dict(parameter=n, **_blank(design)) for n in names]
        return Indices(rows, [], used, dropped)
    mask = np.repeat(keep, design.block)
    yk = np.asarray(y, dtype=float)[mask]
    with warnings.catch_warnings():
        # constant outputs (a parameter the quantity does not depend on) divide 0 by 0: NaN is the answer
        warnings.simplefilter("ignore", RuntimeWarning)
        if design.method == "sobol":
            from SALib.analyze import sobol
            from scipy.stats import norm

            r = sobol.analyze(design.problem, yk, calc_second_order=design.second_order, num_resamples=RESAMPLES,
                              conf_level=CONF_LEVEL, seed=design.seed, keep_resamples=True)
            z = float(norm.ppf(0.5 + CONF_LEVEL / 2))  # as SALib's intervals: z times the resamples' sd
            sums = np.asarray(r["S1_conf_all"]).sum(axis=1)
            rows = [dict(parameter=n, S1=float(r["S1"][i]), S1_conf=float(r["S1_conf"][i]), ST=float(r["ST"][i]),
                         ST_conf=float(r["ST_conf"][i])) for i, n in enumerate(names)]
            s2 = []
            if design.second_order:
                for i in range(len(names)):
                    for j in range(i + 1, len(names)):
                        s2.append(dict(parameter_1=names[i], parameter_2=names[j], S2=float(r["S2"][i, j]),
                                       S2_conf=float(r["S2_conf"][i, j])))
            return Indices(rows, s2, used, dropped, float(np.sum(r["S1"])), z * float(np.std(sums, ddof=1)))
        from SALib.analyze import morris

        r = morris.analyze(design.problem, np.asarray(x, dtype=float)[mask], yk, num_resamples=RESAMPLES,
                           conf_level=CONF_LEVEL, num_levels=design.levels, seed=design.seed)
        rows = [dict(parameter=n, mu_star=float(r["mu_star"][i]), mu_star_conf=float(r["mu_star_conf"][i]),
                     sigma=float(r["sigma"][i]), mu=float(r["mu"][i])) for i, n in enumerate(names)]
        return Indices(rows, [], used, dropped)


def _blank(design: Design) -> dict:
    nan = float("nan")
    if design.method == "sobol":
        return dict(S1=nan, S1_conf=nan, ST=nan, ST_conf=nan)
    return dict(mu_star=nan, mu_star_conf=nan, sigma=nan, mu=nan)
