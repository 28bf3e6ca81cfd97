"""Noise levels of the length and force sensors, from the data alone.

Where they are read.  Length: during the hold the clamp fixes the total length (§4.3.9), so its
samples before the release (pre-stimulus rest included) are the sensor's noise about their mean.
Force: pre-stimulus rest (about its mean) when the data have at least :data:`MIN_REST` samples of
it; else the steady tetanus of the late hold, which is periodic at the stimulus frequency
(docs/spec.md §2) on a slow drift: a cubic trend plus the harmonics of f below the Nyquist
frequency, each with a linearly varying amplitude, are the nuisance terms.  The drift terms are
there because a hold need not have settled by the release (clamped long, as the designed
protocol is, the force still rises over the last 0.4 s before it: ``python
benchmarks/identify_noise.py`` compares the estimate with the true noise there).

How they are read. Each sensor's level is the restricted maximum likelihood (REML) estimate of a
stationary AR(1) noise common to the trials, each trial's nuisance terms (above) being fixed
effects: for a lag-1 correlation rho the series and their designs are Prais-Winsten filtered
(:func:`~musclepipe.studies.identify.residuals.prais_winsten`), the filtered series regressed on
the filtered designs, and rho (in [0, :data:`~musclepipe.studies.identify.residuals.RHO_MAX`])
maximises the restricted likelihood -(N - P) log(RSS / (N - P)) - sum log det(A*^T A*) + (trials)
log(1 - rho^2), N samples, P fitted columns. The level is sqrt(RSS / (N - P) / (1 - rho^2)). Not
the residuals' spread and their lag-1 correlation: correlated noise has most of its power at low
frequencies, where the trend columns take far more than their share of the degrees of freedom, so
both would read low (``tests/test_identify_noise.py`` measures by how much), and the fit check
built on them would then fail fits that are right. On white noise the two agree to the estimate's
own noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from musclepipe.studies.identify.residuals import RHO_MAX, prais_winsten
from musclepipe.studies.identify.trials import Trial

MIN_REST = 50
LATE_HOLD_S = 0.4  # the last 0.4 s of the hold: past the ~0.2 s buildup (§5.1)
TREND_DEGREE = 3  # the slow drift of a hold that has not settled (module doc)


@dataclass(frozen=True)
class NoiseLevel:
    """One sensor's noise: its standard deviation, lag-1 autocorrelation, and the samples less
    the nuisance columns fitted (the estimate's degrees of freedom)."""

    sd: float
    rho: float
    dof: int


def ar1_reml(series: list[tuple[np.ndarray, np.ndarray]]) -> NoiseLevel:
    """REML estimate of a common AR(1) noise (module doc) from (samples, nuisance design) pairs,
    one per independent series."""
    series = [(np.asarray(y, float), np.asarray(A, float)) for y, A in series if y.size > A.shape[1]]
    dof = sum(y.size - A.shape[1] for y, A in series)
    if dof <= 0:
        return NoiseLevel(float("nan"), 0.0, 0)

    def fitted(rho: float) -> tuple[float, float]:
        rss = logdet = 0.0
        for y, A in series:
            q, r = np.linalg.qr(prais_winsten(A, rho))
            u = prais_winsten(y, rho)
            e = u - q @ (q.T @ u)
            rss += float(e @ e)
            logdet += 2.0 * float(np.sum(np.log(np.abs(np.diag(r))))) - np.log1p(-rho * rho)
        return rss, logdet

    rss0, _ = fitted(0.0)
    if not rss0 > 1e-24 * sum(float(y @ y) for y, _ in series):  # noise-free: no correlation to read
        return NoiseLevel(0.0, 0.0, dof)

    def criterion(rho: float) -> float:
        rss, logdet = fitted(rho)
        return dof * np.log(rss / dof) + logdet

    rho = float(minimize_scalar(criterion, bounds=(0.0, RHO_MAX), method="bounded", options={"xatol": 1e-5}).x)
    if criterion(0.0) <= criterion(rho):  # the bounded search never evaluates the end itself
        rho = 0.0
    rss, _ = fitted(rho)
    return NoiseLevel(float(np.sqrt(rss / dof / (1.0 - rho * rho))), rho, dof)


def _constant(n: int) -> np.ndarray:
    return np.ones((n, 1))


def length_level(trials: list[Trial]) -> NoiseLevel:
    """The length sensor's noise, from each trial's samples before the release (module doc)."""
    held = [t.length_mm[t.time_s < t.release_time_s] for t in trials]
    return ar1_reml([(y, _constant(y.size)) for y in held])


def _periodic_design(t: np.ndarray, frequency: float) -> np.ndarray:
    """A cubic trend and the harmonics of ``frequency`` below the Nyquist frequency, each with a
    linearly varying amplitude (module doc)."""
    rate = 1.0 / np.median(np.diff(t))
    k_max = int(np.floor((0.5 * rate - 1e-9) / frequency))
    tc = (t - t.mean()) / max(float(np.ptp(t)), 1e-12)  # scaled: the columns stay well conditioned
    cols = [tc ** d for d in range(TREND_DEGREE + 1)]
    for k in range(1, k_max + 1):
        w = 2 * np.pi * k * frequency * t
        cols += [np.cos(w), np.sin(w), tc * np.cos(w), tc * np.sin(w)]
    return np.column_stack(cols)


def force_window(t: Trial, use_rest: bool) -> np.ndarray:
    """Which of the trial's samples the force noise is read from (pre-stimulus rest, or the late hold)."""
    if use_rest:
        return t.time_s < 0
    return (t.time_s >= max(0.0, t.release_time_s - LATE_HOLD_S)) & (t.time_s < t.release_time_s)


def uses_rest(trials: list[Trial]) -> bool:
    return sum(int(np.sum(t.time_s < 0)) for t in trials) >= MIN_REST * len(trials)


def force_level(trials: list[Trial]) -> NoiseLevel:
    """The force sensor's noise, from pre-stimulus rest (its mean removed) or the late hold (its
    trend and harmonics removed), module doc."""
    rest = uses_rest(trials)
    series = []
    for t in trials:
        w = force_window(t, rest)
        y = t.force_N[w]
        series.append((y, _constant(y.size) if rest else _periodic_design(t.time_s[w], t.frequency_hz)))
    return ar1_reml(series)


def force_noise(trials: list[Trial]) -> float:
    return force_level(trials).sd


def levels(trials: list[Trial]) -> tuple[NoiseLevel, NoiseLevel]:
    """(length, force) noise of the trials."""
    return length_level(trials), force_level(trials)
