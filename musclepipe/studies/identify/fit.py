"""Weighted output-error least squares over all trials at once, multi-start, with linearised
(Gauss-Newton) 95 % intervals and a model-fit check.

The cost is sum over trials and samples of ((sim - data) / sigma)^2 for the total length and
the tendon force (:mod:`musclepipe.studies.identify.forward`), minimised by
:func:`scipy.optimize.least_squares` (trust-region reflective, inside the prior's bounds) from
the prior's nominal point and from ``starts - 1`` points drawn uniformly in the bounds.  The
covariance is s^2 (J^T J)^-1 on the unknowns the data reach, with J the whitened Jacobian at the
optimum and s^2 = SSR / (N - p); the residual-to-noise ratio sqrt(SSR / N) is ~1 when the model
explains the data down to the noise measured in the hold.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from musclepipe.studies.identify import noise as noise_mod
from musclepipe.studies.identify.forward import Forward, Simulated
from musclepipe.studies.identify.fvform import NodeForm
from musclepipe.studies.identify.prior import Prior, default_prior
from musclepipe.studies.identify.trials import Trial, check_trials

MISFIT_RATIO = 1.1  # residual / noise above this: the model does not explain the data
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


@dataclass
class Identification:
    """What :func:`identify` found."""

    frequency: int
    names: tuple[str, ...]
    x: np.ndarray
    cov: np.ndarray  # NaN rows/columns for unknowns the data do not reach
    nodes: np.ndarray  # fv velocity nodes (cm/s)
    ratios: np.ndarray  # fv/fv(0) at the nodes
    ratio_sd: np.ndarray
    identified: np.ndarray
    vf_range: tuple[float, float]  # filtered CE velocity the fitted runs explore (cm/s)
    noise: tuple[float, float]
    noise_given: bool
    ratio_to_noise: float
    ratio_by_signal: tuple[float, float]
    sim: Simulated
    trials: list[Trial]
    prior: Prior
    parameters: dict[str, tuple[float, float, float]]  # name -> (estimate, sd, nominal) physical
    starts: list[float]  # cost of every start
    seconds: float
    evaluations: int

    @property
    def fits(self) -> bool:
        return self.ratio_to_noise <= MISFIT_RATIO

    def warning(self) -> str | None:
        if self.fits:
            return None
        return (f"warning: the model does not fit these data (residual/noise {self.ratio_to_noise:.3g} > "
                f"{MISFIT_RATIO}; length {self.ratio_by_signal[0]:.3g}, force {self.ratio_by_signal[1]:.3g}): "
                "its structure or fixed parameters differ from the muscle's, so the intervals are not trustworthy")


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


def identify(trials: list[Trial], prior: Prior | None = None, *, noise: tuple[float, float] | None = None,
             starts: int = 2, seed: int = 0, max_nfev: int = 30, max_halfwidth: float = MAX_HALFWIDTH) -> Identification:
    """fv/fv(0), the force scale and the free parameters from quick-release trials (module doc).

    ``noise``: (length mm, force N) standard deviations; default estimated from the data
    (:mod:`musclepipe.studies.identify.noise`).  A node is ``identified`` when it lies within the
    filtered CE velocities the fitted runs explore and its 95 % half-width is <= ``max_halfwidth``.
    """
    t0 = time.perf_counter()
    trials = check_trials(list(trials))
    prior = default_prior() if prior is None else prior
    given = noise is not None
    sig = tuple(float(s) for s in (noise if given else noise_mod.estimate(trials)))
    sig = (max(sig[0], NOISE_FLOOR), max(sig[1], NOISE_FLOOR))
    fw = Forward(trials, prior, sig)
    rng = np.random.default_rng(seed)
    x0s = [fw.x0.copy()]
    for _ in range(max(1, starts) - 1):
        x0 = rng.uniform(fw.lower, fw.upper)
        # fv unknowns start near the prior table: far-off tables are not a plausible muscle
        x0[:fw.n_fv] = np.clip(fw.x0[:fw.n_fv] * rng.uniform(0.8, 1.2, fw.n_fv), fw.lower[:fw.n_fv], fw.upper[:fw.n_fv])
        x0s.append(x0)
    # the starts run side by side: the kernel releases the GIL, so each core takes one
    with ThreadPoolExecutor(max_workers=min(len(x0s), os.cpu_count() or 1)) as pool:
        done = list(pool.map(lambda x0: _one_start(Forward(trials, prior, sig), x0, max_nfev), x0s))
    costs = [c for _, c, _ in done]
    best = min(done, key=lambda d: d[1])[0]
    fw.calls = sum(n for _, _, n in done)
    x = best.x.copy()
    fw.set_window(None)
    sim = fw.evaluate(x)
    active = fw.active(x, sim.vf_range)
    # unknowns the fitted runs never reach: back to the prior (nothing in the data moved them)
    x[:fw.n_fv] = np.where(active[:fw.n_fv], x[:fw.n_fv], fw.form.x0)
    J = np.vstack([fw.jacobian(x, sim), fw.prior_jacobian()])
    N, p = sim.residuals.size, int(active.sum())
    ssr = float(sim.residuals @ sim.residuals)
    cov = _covariance(J, np.ones(x.size, bool), max(1.0, ssr / max(1, N - p)))
    nf = fw.n_fv
    G = fw.form.gradient(x[:nf])
    cov_fv = cov[:nf, :nf]
    ratio_var = np.einsum("ij,jk,ik->i", G, np.nan_to_num(cov_fv, nan=0.0), G)
    ratio_sd = np.sqrt(np.maximum(ratio_var, 0.0))
    nodes = fw.form.nodes
    lo, hi = sim.vf_range
    ratio_sd[nodes == 0.0] = 0.0  # fv/fv(0) = 1 at v = 0 by definition
    identified = (nodes >= lo) & (nodes <= hi) & np.isfinite(ratio_sd) & (Z95 * ratio_sd <= max_halfwidth)
    identified |= nodes == 0.0
    params = {"force_scale": (float(x[nf]), float(np.sqrt(cov[nf, nf])), 1.0)}
    for j, f in enumerate(prior.free):
        i = nf + 1 + j
        params[f.name] = (f.nominal * float(x[i]), f.nominal * float(np.sqrt(cov[i, i])), f.nominal)
    by = []
    for part in (0, 1):  # length, force residuals of every trial
        chunks, at = [], 0
        for keep in fw.keep:
            n = int(keep.sum())
            chunks.append(sim.residuals[at + part * n:at + (part + 1) * n])
            at += 2 * n
        r = np.concatenate(chunks)
        by.append(float(np.sqrt(r @ r / r.size)))
    return Identification(fw.frequency, fw.names, x, cov, nodes, fw.ratios(x), ratio_sd, identified, sim.vf_range,
                          sig, given, float(np.sqrt(ssr / N)), (by[0], by[1]), sim, trials, prior, params, costs,
                          time.perf_counter() - t0, fw.calls)
