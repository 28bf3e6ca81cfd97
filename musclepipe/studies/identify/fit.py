"""Weighted output-error least squares over all trials at once, multi-start, with linearised
(Gauss-Newton) 95 % intervals that hold under correlated residuals, a model-fit check whose
power grows with the data, and a refit with a wider prior where a parameter ends on its bound.

The cost is sum over trials and samples of ((sim - data) / sigma)^2 for the total length and
the tendon force (:mod:`musclepipe.studies.identify.forward`), minimised by
:func:`scipy.optimize.least_squares` (trust-region reflective, inside the prior's bounds) from
the prior's nominal point and from ``starts - 1`` points drawn uniformly in the bounds.  The
covariance (:mod:`.residuals`) is a sandwich with a Newey-West meat per trial and sensor after
an AR(1) prewhitening (``"prewhitened"``, the default), without it (``"hac"``), or
s^2 (J^T J)^-1 (``"iid"``), on the unknowns the data reach, J the whitened Jacobian at the
optimum.  The fit check (:mod:`.residuals`) compares the residuals with the noise measured on
samples the fit does not need; when it fails no node is claimed identified.  The spline form's
knots, unless the prior gives them, are chosen by leave-one-trial-out cross-validation
(:func:`_fit_spline`, :mod:`.splinecv`).  What is found is an
:class:`~musclepipe.studies.identify.identification.Identification`.
"""

from __future__ import annotations

import dataclasses
import os
import time
from concurrent.futures import ThreadPoolExecutor
import numpy as np
from scipy import optimize, stats
from threadpoolctl import threadpool_limits

from musclepipe.studies.identify import noise as noise_mod
from musclepipe.studies.identify import residuals as rs
from musclepipe.studies.identify import splinecv
from musclepipe.studies.identify.forward import Forward, Simulated
from musclepipe.studies.identify.identification import (Covariance, FitRecord, FvEstimate, Identification, NoiseCheck,
                                                        PriorOutcome)
from musclepipe.studies.identify.fvform import HillForm, NodeForm
from musclepipe.studies.identify.prior import Prior, default_prior, widened
from musclepipe.studies.identify.trials import Trial, check_trials

MAX_HALFWIDTH = 0.03  # fv/fv(0) interval half-width above which a node is not claimed identified
Z95 = float(stats.norm.ppf(0.975))
#: Fitted time after the release, stage by stage (None: all): an oscillation's phase error grows
#: with time, so a fit of the whole trace from afar creeps; the hold alone already fixes fv over the
#: buildup's velocities and the muscle's stiffness and damping, each stage starts near the next one's
#: optimum (a continuation; Gauss-Newton from 2 % off converges in two steps).
WINDOWS_S = (0.0, 0.01, 0.03, 0.08, None)
NOISE_FLOOR = 1e-9
#: Stop when an iteration lowers the cost by less than FTOL of it: with ~N/2 = 8000 that is
#: 0.08, far below a change the data could tell (a cost change of 0.5 is one sd of chi^2/2 ... 1).
FTOL = 1e-5  # noise-free (simulated) data: whitening stays finite; the fit check then warns
COVARIANCES = ("hac", "prewhitened", "iid")
ON_BOUND = 0.005  # a parameter within 0.5 % of a bound (relative to the bound) is on it


def _solve(fw: Forward, x0: np.ndarray, max_nfev: int):
    cache: dict[bytes, Simulated] = {}

    def sim(x):
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = fw.evaluate(x)
        return cache[key]

    P = fw.prior_jacobian()
    res = optimize.least_squares(lambda x: np.concatenate([sim(x).residuals, fw.prior_residuals(x)]), x0,
                                 jac=lambda x: np.vstack([fw.jacobian(x, sim(x)), P]),
                                 bounds=(fw.lower, fw.upper), method="trf", x_scale=1.0,
                                 xtol=1e-8, ftol=FTOL, gtol=1e-10, max_nfev=max_nfev)
    return res


def _one_start(fw: Forward, x0: np.ndarray, max_nfev: int):
    """One start's staged fit: (result, cost, simulate_batch calls)."""
    for window in WINDOWS_S:  # continuation: the hold, then ever more of the release
        fw.set_window(window)
        res = _solve(fw, x0, max_nfev)
        x0 = res.x
    # nodes outside the explored velocities are set by slopes at its edges alone and can be
    # caught far off in an early stage: once more from the prior's values for them
    lo, hi = fw.evaluate(res.x).vf_range
    nodes = fw.form.nodes[fw.form.free] if isinstance(fw.form, NodeForm) else None
    if nodes is not None and np.any((nodes < lo) | (nodes > hi)):
        x1 = res.x.copy()
        x1[:fw.n_fv] = np.where((nodes < lo) | (nodes > hi), fw.form.x0, x1[:fw.n_fv])
        again = _solve(fw, x1, max_nfev)
        res = again if again.cost < res.cost else res
    return res, float(2 * res.cost), fw.calls


def _covariance(J: np.ndarray, active: np.ndarray, s2: float) -> np.ndarray:
    p = J.shape[1]
    cov = np.full((p, p), np.nan)
    a = np.flatnonzero(active & (np.linalg.norm(J, axis=0) > 0))
    u, sv, vt = np.linalg.svd(J[:, a], full_matrices=False)
    keep = sv > sv[0] * 1e-10
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    cov[np.ix_(a, a)] = s2 * inv
    return cov


def _rows(fw: Forward) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per trial, the residual rows of its length and its force samples (sample for sample)."""
    rows, at = [], 0
    for keep in fw.keep:
        n = int(keep.sum())
        rows.append((np.arange(at, at + n), np.arange(at + n, at + 2 * n)))
        at += 2 * n
    return rows


def _segments(r: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    """r split into its runs of consecutive True in mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > 1) + 1
    return [r[part] for part in np.split(idx, cut)]


def fit_checks(trials: list[Trial], fw: Forward, r: np.ndarray, levels: tuple[noise_mod.NoiseLevel, noise_mod.NoiseLevel],
               given: bool) -> tuple[rs.ChannelCheck, ...]:
    """The fit check of :mod:`.residuals`, on the samples the noise ``levels`` (length, force:
    :func:`.noise.levels`) were not read from; ``given``: the levels the fit weighs by are the
    user's (their correlations are still the data's)."""
    rows = _rows(fw)
    rest = noise_mod.uses_rest(trials)
    length, force = levels
    seg_l, seg_f = [], []
    for t, keep, (il, jf) in zip(trials, fw.keep, rows):
        tk = t.time_s[keep]
        seg_l += _segments(r[il], tk >= t.release_time_s)
        seg_f += _segments(r[jf], ~noise_mod.force_window(t, rest)[keep])
    rate = float(np.median([t.rate_hz for t in trials]))
    n_l = None if given else length.dof
    n_f = None if given else force.dof
    # rho is read from the noise samples even where the levels are given
    return (rs.check_channel("length", seg_l, length.rho, n_l, rate, length.dof),
            rs.check_channel("force", seg_f, force.rho, n_f, rate, force.dof))


def _fit(trials, prior, sig, starts, seed, max_nfev, x_start=None):
    """Every start's staged fit; the best result, its costs and the simulate_batch calls."""
    fw = Forward(trials, prior, sig)
    if x_start is not None:
        x0s = [np.clip(x_start, fw.lower, fw.upper)]
    else:
        rng = np.random.default_rng(seed)
        x0s = [fw.x0.copy()]
        for _ in range(max(1, starts) - 1):
            x0 = rng.uniform(fw.lower, fw.upper)
            # fv unknowns start near the prior table: far-off tables are not a plausible muscle
            x0[:fw.n_fv] = np.clip(fw.x0[:fw.n_fv] * rng.uniform(0.8, 1.2, fw.n_fv), fw.lower[:fw.n_fv],
                                   fw.upper[:fw.n_fv])
            x0s.append(x0)
    # the starts run side by side: the kernel releases the GIL, so each core takes one
    with ThreadPoolExecutor(max_workers=min(len(x0s), os.cpu_count() or 1)) as pool:
        done = list(pool.map(lambda x0: _one_start(Forward(trials, prior, sig), x0, max_nfev), x0s))
    best = min(done, key=lambda d: d[1])[0]
    fw.calls = sum(n for _, _, n in done)
    return fw, best.x.copy(), [c for _, c, _ in done]


def _at_bound(fw: Forward, x: np.ndarray) -> np.ndarray:
    tol = 1e-6 * np.maximum(1.0, np.maximum(np.abs(fw.lower), np.abs(fw.upper)))
    return (x - fw.lower <= tol) | (fw.upper - x <= tol)


def _fit_spline(trials, prior, sig, starts, seed, max_nfev, levels, given):
    """The spline form with its knots chosen by leave-one-trial-out cross-validation
    (:mod:`.splinecv`): a staged, multi-start fit of the coarsest candidate over the velocities
    the prior's muscle explores; then every candidate over the velocities that fit explores, each
    from the one before's curve, over the whole record; the lowest score among those that pass
    the fit check kept (among all when none does), its fit solved once more from where it ended.  Returns what :func:`_fit` does, the prior with the chosen knots,
    and every candidate's record."""
    nodes = prior.nodes(trials[0].frequency_hz)
    pilot = Forward(trials, dataclasses.replace(prior, knots_cm_s=tuple(nodes)), sig)
    lo, hi = splinecv.shared_range(pilot.evaluate(pilot.x0).vf_ranges)
    first = dataclasses.replace(prior, knots_cm_s=splinecv.candidate_knots(lo, hi, nodes)[0])
    fw, x, costs = _fit(trials, first, sig, starts, seed, max_nfev)
    fw.set_window(None)
    sim = fw.evaluate(x)
    lo, hi = splinecv.shared_range(sim.vf_ranges)
    calls = fw.calls + pilot.calls
    fits = []
    for knots in splinecv.candidate_knots(lo, hi, nodes):
        pr = dataclasses.replace(prior, knots_cm_s=knots)
        fk = Forward(trials, pr, sig)  # the whole record
        x0 = np.concatenate([fk.form.steps(fw.form.at(x[:fw.n_fv], fk.form.knots)), x[fw.n_fv:]])
        res = _solve(fk, np.clip(x0, fk.lower, fk.upper), max_nfev)
        calls += fk.calls
        nd = res.fun.size - fk.n_fv  # the data's rows, then the prior's
        s = splinecv.loto(res.jac[:nd], res.fun[:nd], res.jac[nd:], res.fun[nd:], _rows(fk), _at_bound(fk, res.x))
        ok = all(c.ok for c in fit_checks(trials, fk, res.fun[:nd], levels, given))
        fits.append((pr, fk, res, s, ok))
        fw, x = fk, res.x.copy()
    counted = splinecv.scored(sim.vf_ranges)
    best, diffs = splinecv.choose([f[3] for f in fits], counted, [f[4] for f in fits])
    records = []
    for i, ((pr, fk, res, s, ok), (d, se)) in enumerate(zip(fits, diffs)):
        nd = res.fun.size - fk.n_fv
        records.append({"knots": splinecv.inside_count(pr.knots_cm_s, lo, hi), "knots_cm_s": list(pr.knots_cm_s),
                        "unknowns": int(fk.active(res.x, fk.evaluate(res.x).vf_range).sum()),
                        "ssr": float(res.fun[:nd] @ res.fun[:nd]), "loto_cv": float(np.sum(s[counted])),
                        "trials_scored": int(counted.sum()),
                        "cv_minus_chosen": d, "cv_minus_chosen_se": se, "fit_ok": ok, "chosen": i == best})
    pr, fk, res = fits[best][:3]
    # a trust region that shrank on the way can stop short of the optimum (ftol): once more
    again = _solve(fk, res.x, max_nfev)
    x = (again if again.cost < res.cost else res).x.copy()
    fk.calls += calls
    return fk, x, costs, pr, records


def _form_parameters(fw: Forward, x: np.ndarray, cov: np.ndarray) -> dict[str, tuple[float, float, float]]:
    """A continuous form's own parameters, (estimate, sd, nan: no thesis value): the hill form's
    four unknowns and a/F0, b (sd by the delta method); none for the table and the spline."""
    if not isinstance(fw.form, HillForm):
        return {}
    nf = fw.n_fv
    u, C = x[:nf], np.nan_to_num(cov[:nf, :nf])
    out = {n: (float(u[j]), float(np.sqrt(max(C[j, j], 0.0))), float("nan")) for j, n in enumerate(fw.form.names)}
    for name, value in fw.form.derived(u).items():
        g = np.zeros(nf)
        for j in range(nf):
            e = np.zeros(nf)
            e[j] = 1e-6 * max(1.0, abs(u[j]))
            g[j] = (fw.form.derived(u + e)[name] - fw.form.derived(u - e)[name]) / (2 * e[j])
        out[name] = (value, float(np.sqrt(max(g @ C @ g, 0.0))), float("nan"))
    return out


def _on_bound(fw: Forward, x: np.ndarray) -> dict[str, tuple[bool, bool]]:
    """Per free parameter (and the force scale): (at its low bound, at its high bound)."""
    out = {}
    for j in range(fw.n_fv, x.size):
        lo, hi = fw.lower[j], fw.upper[j]
        out[fw.names[j]] = (abs(x[j] - lo) <= ON_BOUND * abs(lo), abs(x[j] - hi) <= ON_BOUND * abs(hi))
    return out


# One BLAS thread: the fit's matrices are small (thousands of rows, tens of columns), its starts run
# in threads of their own, and OpenBLAS's threads beside them only spin (docs/performance.md, Identification)
@threadpool_limits.wrap(limits=1, user_api="blas")
def identify(trials: list[Trial], prior: Prior | None = None, *, noise: tuple[float, float] | None = None,
             starts: int = 2, seed: int = 0, max_nfev: int = 30, max_halfwidth: float = MAX_HALFWIDTH,
             covariance: str = "prewhitened", prior_widen: float = 4.0, velocities=None) -> Identification:
    """fv/fv(0), the force scale and the free parameters from quick-release trials (module doc).

    ``noise``: (length mm, force N) standard deviations; default estimated from the data
    (:mod:`musclepipe.studies.identify.noise`).  A node is ``identified`` when the fit check
    passes, it lies within the filtered CE velocities the fitted runs explore and its 95 %
    half-width is <= ``max_halfwidth``.  ``covariance``: "hac", "prewhitened" or "iid" (:mod:`.residuals`).
    A free parameter that ends within 0.5 % of a bound is refitted once with that bound widened
    ``prior_widen`` times (:func:`~musclepipe.studies.identify.prior.widened`; 1: never).
    ``velocities``: where fv/fv(0) is reported (cm/s; default the prior's nodes, i.e. the thesis
    table's).
    """
    if covariance not in COVARIANCES:
        raise ValueError(f"covariance {covariance!r} is not one of {COVARIANCES}")
    t0 = time.perf_counter()
    trials = check_trials(list(trials))
    prior = default_prior() if prior is None else prior
    given = noise is not None
    levels = noise_mod.levels(trials)
    sig = tuple(float(s) for s in (noise if given else (levels[0].sd, levels[1].sd)))
    sig = (max(sig[0], NOISE_FLOOR), max(sig[1], NOISE_FLOOR))
    spline_cv = []
    if prior.form == "spline" and prior.knots_cm_s is None:
        fw, x, costs, prior, spline_cv = _fit_spline(trials, prior, sig, starts, seed, max_nfev, levels, given)
    else:
        fw, x, costs = _fit(trials, prior, sig, starts, seed, max_nfev)
    calls = fw.calls
    notes = []
    hit = {k: v for k, v in _on_bound(fw, x).items() if any(v) and k != "force_scale"}
    if hit and prior_widen > 1:
        sides = {k: ("low" if v[0] else "high") for k, v in hit.items()}
        wider, notes = widened(prior, sides, prior_widen)
        phys = {**fw.parameters(x)}
        x_start = np.concatenate([x[:fw.n_fv + 1], [phys[f.name] / f.nominal for f in wider.free]])
        fw2, x2, costs2 = _fit(trials, wider, sig, 1, seed, max_nfev, x_start)
        # from that far off (the first fit's residual is large) the staged fit can stop on its
        # evaluation budget: the whole record once more from where it ended, kept if better
        fw2.set_window(None)
        polish = _solve(fw2, x2, max_nfev)
        if 2 * polish.cost < min(costs2):
            x2, costs2 = polish.x.copy(), [*costs2, float(2 * polish.cost)]
        calls += fw2.calls
        notes.append(f"refitted from the optimum with the wider prior: cost {min(costs):.6g} -> {min(costs2):.6g}")
        fw, x, prior, costs = fw2, x2, wider, costs + costs2
    fw.set_window(None)
    sim = fw.evaluate(x)
    active = fw.active(x, sim.vf_range)
    # unknowns the fitted runs never reach: back to the prior (nothing in the data moved them)
    x[:fw.n_fv] = np.where(active[:fw.n_fv], x[:fw.n_fv], fw.form.x0)
    Jd = fw.jacobian(x, sim)
    P = fw.prior_jacobian()
    r = sim.residuals
    N, p = r.size, int(active.sum())
    for c in spline_cv:  # the chosen candidate's unknowns as finally fitted (the BIC's k)
        c["unknowns"] = p if c["chosen"] else c["unknowns"]
    ssr = float(r @ r)
    rows = _rows(fw)
    acf, lags = [], []
    for t, (il, jf) in zip(trials, rows):
        a_l, a_f = rs.autocorrelation(r[il]), rs.autocorrelation(r[jf])
        acf += [(t.name, "length", a_l), (t.name, "force", a_f)]
        lags.append(rs.bandwidth(il.size, max(a_l[0], a_f[0])))
    cov_iid = _covariance(np.vstack([Jd, P]), np.ones(x.size, bool), max(1.0, ssr / max(1, N - p)))
    if covariance == "prewhitened":
        cov, lags = rs.prewhitened_sandwich(Jd, r, P, rows)
    else:
        cov = rs.sandwich(Jd, r, P, rows, lags) if covariance == "hac" else cov_iid
    checks = fit_checks(trials, fw, r, levels, given)
    nf = fw.n_fv
    nodes = np.asarray(prior.nodes(fw.frequency) if velocities is None else velocities, float)
    G = fw.form.gradient_at(x[:nf], nodes)
    cov_fv = cov[:nf, :nf]
    ratio_var = np.einsum("ij,jk,ik->i", G, np.nan_to_num(cov_fv, nan=0.0), G)
    ratio_sd = np.sqrt(np.maximum(ratio_var, 0.0))
    lo, hi = sim.vf_range
    ratio_sd[nodes == 0.0] = 0.0  # fv/fv(0) = 1 at v = 0 by definition
    fit_ok = all(c.ok for c in checks)
    identified = (fit_ok & (nodes >= lo) & (nodes <= hi) & np.isfinite(ratio_sd)
                  & (Z95 * ratio_sd <= max_halfwidth))
    identified |= nodes == 0.0
    params = {"force_scale": (float(x[nf]), float(np.sqrt(cov[nf, nf])), 1.0)}
    bounds = {"force_scale": (float(fw.lower[nf]), float(fw.upper[nf]))}
    params.update(_form_parameters(fw, x, cov))
    for j, f in enumerate(prior.free):
        i = nf + 1 + j
        params[f.name] = (f.nominal * float(x[i]), f.nominal * float(np.sqrt(cov[i, i])), f.nominal)
        bounds[f.name] = (f.low, f.high)
    on_bound = {k: bool(any(v)) for k, v in _on_bound(fw, x).items()}
    by = []
    for part in (0, 1):  # length, force residuals of every trial
        rr = np.concatenate([r[rw[part]] for rw in rows])
        by.append(float(np.sqrt(rr @ rr / rr.size)))
    fw.calls = calls
    fv = FvEstimate(nodes=nodes, ratios=fw.form.at(x[:nf], nodes), sd=ratio_sd, identified=identified,
                    explored=sim.vf_range, form="table" if prior.form == "nodes" else prior.form,
                    spline_cv=tuple(spline_cv))
    check = NoiseCheck(levels=sig, given=given, ratio_to_noise=float(np.sqrt(ssr / N)), by_signal=(by[0], by[1]),
                       acf=tuple(acf), lags=tuple(lags), checks=checks)
    fitted = FitRecord(names=fw.names, x=x, sim=sim, starts=tuple(costs), seconds=time.perf_counter() - t0,
                       evaluations=fw.calls, reached=p)
    outcome = PriorOutcome(prior=prior, parameters=params, bounds=bounds, on_bound=on_bound, widened=tuple(notes))
    return Identification(frequency=fw.frequency, trials=tuple(trials), fv=fv, check=check,
                          uncertainty=Covariance(cov=cov, cov_iid=cov_iid, kind=covariance), fitted=fitted,
                          outcome=outcome)
