"""The spline form's smoothness, chosen by leave-one-trial-out cross-validation.

**Candidates.**  Knots spread evenly over the filtered CE velocities that at least two trials of
the fit explore (:func:`shared_range`: a knot only one trial reaches has no other trial to be
predicted from when that one is left out, so the score below cannot judge it), :data:`COUNTS` of them (2, 4, 8, 16: each set the one before with every interval halved when the
range is the same), split between the shortening and the lengthening side by their lengths, a
side shorter than :data:`MIN_SPACING` getting none; only sets whose spacing is at least
:data:`MIN_SPACING` (what the velocities a quick release sweeps through can tell apart is the
data's business, but a knot every half cm/s is already ~20 unknowns on the thesis protocol's
0 ... 10 cm/s).  Beyond that range the knots are the prior table's nodes (those more than
:data:`MIN_SPACING` past its edge): the one segment up to the next of them takes the velocities a
single trial reaches, and fv farther out stays at the prior table, as the table form keeps it.  v = 0 is always a knot (fv/fv(0) = 1 there).

**Score.**  The prediction error of each trial from a fit to the other trials, summed:
sum_k |e_-k|^2 on the whitened residuals, over the trials whose explored velocities the others
span to within :data:`MIN_SPACING` (:func:`scored`: the trial that alone reaches the fastest
shortening would be predicted by extrapolation, and its error, large for every candidate, would
only add noise; it is still fitted).  Trials, not samples: a trial's residuals are
correlated in time (the noise, and a misfit more so), so a sample left out is predicted by its
neighbours and sample-level CV (or GCV) favours knots that follow the noise.  The fit without
trial k is not recomputed: from the candidate's converged fit, one Gauss-Newton step without
trial k's rows, x_-k = x - (A - J_k^T J_k)^-1 (g - J_k^T r_k) (A = J^T J + P^T P with the weak
prior's rows P, g the whole gradient, ~0 at convergence), and e_-k = r_k + J_k (x_-k - x), which
is (I - H_kk)^-1 r_k with H = J A^-1 J^T.  Unknowns on a bound (a flat step at 0) are held there.
``tests/test_identify_spline.py`` checks it against a real refit.

**Choice.**  The candidate with the lowest score among those that pass the fit check
(:mod:`.residuals`; among all when none does), as ``auto`` chooses among forms, and not the
smallest within one standard error of it: with trials that each explore their own band of
velocities (the thesis protocol's loads) a trial left out takes with it most of what pins the
knots in its band, so the score is noisy and leans to few knots, and the fit check, which
sees every sample, says when they are too few.  A spline too coarse for the muscle's fv biases the nodes by more than their intervals say
(the intervals are the fitted form's), one too fine only widens the intervals, so the cheaper
error is toward more knots.  Every candidate's knots, unknowns, SSR, score and its difference
from the chosen one with that difference's standard error over trials go to summary.txt and
summary.json.
"""

from __future__ import annotations

import numpy as np

COUNTS = (2, 4, 8, 16)  # knots inside the explored velocities, v = 0 aside
MIN_SPACING = 0.5  # cm/s


def candidate_knots(vmin: float, vmax: float, nodes, counts=COUNTS,
                    min_spacing: float = MIN_SPACING) -> list[tuple[float, ...]]:
    """The candidate knot sets for explored filtered velocities [vmin, vmax] (module doc),
    coarsest first, each once."""
    nodes = np.asarray(nodes, float)
    neg, pos = max(0.0, -float(vmin)), max(0.0, float(vmax))
    sides = [s if s >= min_spacing else 0.0 for s in (neg, pos)]
    if not sum(sides):  # nothing explored beyond MIN_SPACING: the prior's nodes
        return [tuple(float(v) for v in np.unique(np.concatenate([nodes, [0.0]])))]
    outer = nodes[(nodes < -(neg + min_spacing)) | (nodes > pos + min_spacing)]
    out: list[tuple[float, ...]] = []
    for n in counts:
        inside = []
        for sign, length in zip((-1.0, 1.0), sides):
            if length == 0.0:
                continue
            m = max(1, int(round(n * length / sum(sides))))
            if length / m < min_spacing:
                break
            inside += list(sign * length * np.arange(1, m + 1) / m)
        else:
            knots = tuple(float(v) for v in np.unique(np.round(np.concatenate([inside, outer, [0.0]]), 6)))
            if knots not in out:
                out.append(knots)
    return out


def shared_range(ranges) -> tuple[float, float]:
    """The filtered velocities at least two trials explore (the second lowest of the trials'
    minima, the second highest of their maxima), from their per-trial (min, max)."""
    lo = sorted(a for a, _ in ranges)
    hi = sorted(b for _, b in ranges)
    return (lo[1], hi[-2]) if len(lo) > 1 else (lo[0], hi[0])


def scored(ranges, min_spacing: float = MIN_SPACING) -> np.ndarray:
    """Which trials the score counts: those whose explored velocities reach at most
    ``min_spacing`` beyond every other trial's (one that goes farther would be predicted by
    extrapolation, which says nothing of the knots inside)."""
    out = []
    for k, (a, b) in enumerate(ranges):
        rest = [r for j, r in enumerate(ranges) if j != k]
        out.append(not rest or (a >= min(r[0] for r in rest) - min_spacing and b <= max(r[1] for r in rest) + min_spacing))
    return np.array(out, bool)


def inside_count(knots, vmin: float, vmax: float) -> int:
    """Knots within the explored velocities, v = 0 aside."""
    k = np.asarray(knots, float)
    return int(np.sum((k >= vmin - 1e-5) & (k <= vmax + 1e-5) & (k != 0.0)))


def loto(J: np.ndarray, r: np.ndarray, P: np.ndarray, rp: np.ndarray, trial_rows, hold: np.ndarray) -> np.ndarray:
    """Per trial, |e_-k|^2: the whitened residuals of trial k predicted by the linearised fit
    without it (module doc).  ``J``, ``r``: the data rows' Jacobian and residuals; ``P``, ``rp``:
    the prior's rows and residuals; ``trial_rows``: per trial its row indices (any number of
    arrays); ``hold``: unknowns held where they are (on a bound)."""
    cols = np.flatnonzero(~np.asarray(hold, bool))
    Jc, Pc = J[:, cols], P[:, cols]
    A = Jc.T @ Jc + Pc.T @ Pc
    g = Jc.T @ r + Pc.T @ rp
    out = []
    for rows in trial_rows:
        idx = np.concatenate([np.asarray(i) for i in rows])
        Jk, rk = Jc[idx], r[idx]
        step = -np.linalg.lstsq(A - Jk.T @ Jk, g - Jk.T @ rk, rcond=None)[0]
        e = rk + Jk @ step
        out.append(float(e @ e))
    return np.array(out)


def choose(scores: list[np.ndarray], counted: np.ndarray | None = None,
           fit_ok=None) -> tuple[int, list[tuple[float, float]]]:
    """The candidate with the lowest score summed over the ``counted`` trials (default all) among
    those whose ``fit_ok`` (default all; all when none is); and for every candidate (its score
    minus the chosen one's, that difference's standard error over the counted trials)."""
    counted = np.ones(len(scores[0]), bool) if counted is None else np.asarray(counted, bool)
    totals = [float(np.sum(np.asarray(s)[counted])) for s in scores]
    pool = [i for i, ok in enumerate(fit_ok if fit_ok is not None else [True] * len(scores)) if ok]
    best = min(pool or range(len(scores)), key=lambda i: totals[i])
    diffs = []
    for s in scores:
        d = (np.asarray(s) - np.asarray(scores[best]))[counted]
        se = float(np.sqrt(d.size) * np.std(d, ddof=1)) if d.size > 1 else float("nan")
        diffs.append((float(np.sum(d)), se))
    return best, diffs
