"""Noise levels of the length and force sensors, from the data alone.

Length: during the hold the clamp fixes the total length (§4.3.9), so its spread before the
release (pre-stimulus rest included) is the sensor's noise.  Force: pre-stimulus rest when the
data have at least :data:`MIN_REST` samples of it; else the steady tetanus of the late hold,
which is periodic at the stimulus frequency (docs/spec.md §2) on a slow drift: a cubic trend plus the
harmonics of f below the Nyquist frequency, each with a linearly varying amplitude, is fitted by
linear least squares and the residual's spread, corrected for the fitted degrees of freedom, is
the noise.  Pooled over trials (one sensor each).  The drift terms are there because a hold need
not have settled by the release: clamped long (CE initial 57.5 mm, the designed protocol's), the
force still rises from 11.05 to 15.21 N over the last 0.4 s before a release at 0.75 s, and a
linear trend with fixed harmonics then read 2.76-3.20 x the true noise (seeds 1000-1002); the
cubic and modulated terms read 0.988-1.009 x there, and change the thesis protocol's estimate by
<= 0.31 % (``python benchmarks/identify_noise.py``).
"""

from __future__ import annotations

import numpy as np

from musclepipe.studies.identify.trials import Trial

MIN_REST = 50
LATE_HOLD_S = 0.4  # the last 0.4 s of the hold: past the ~0.2 s buildup (§5.1)
TREND_DEGREE = 3  # the slow drift of a hold that has not settled (module doc)


def _pooled(sq: float, dof: int) -> float:
    return float(np.sqrt(sq / dof)) if dof > 0 else float("nan")


def length_samples(trials: list[Trial]) -> list[np.ndarray]:
    """Per trial, the length's deviations from its mean before the release (noise alone)."""
    out = []
    for t in trials:
        held = t.length_mm[t.time_s < t.release_time_s]
        out.append(held - held.mean())
    return out


def length_noise(trials: list[Trial]) -> float:
    samples = length_samples(trials)
    return _pooled(sum(float(d @ d) for d in samples), sum(d.size - 1 for d in samples))


def _periodic_residual(t: np.ndarray, y: np.ndarray, frequency: float) -> tuple[np.ndarray, int]:
    rate = 1.0 / np.median(np.diff(t))
    k_max = int(np.floor((0.5 * rate - 1e-9) / frequency))
    tc = (t - t.mean()) / max(float(np.ptp(t)), 1e-12)  # scaled: the columns stay well conditioned
    cols = [tc ** d for d in range(TREND_DEGREE + 1)]
    for k in range(1, k_max + 1):
        w = 2 * np.pi * k * frequency * t
        cols += [np.cos(w), np.sin(w), tc * np.cos(w), tc * np.sin(w)]
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return y - A @ coef, y.size - A.shape[1]


def force_window(t: Trial, use_rest: bool) -> np.ndarray:
    """Which of the trial's samples the force noise is read from (pre-stimulus rest, or the late hold)."""
    if use_rest:
        return t.time_s < 0
    return (t.time_s >= max(0.0, t.release_time_s - LATE_HOLD_S)) & (t.time_s < t.release_time_s)


def uses_rest(trials: list[Trial]) -> bool:
    return sum(int(np.sum(t.time_s < 0)) for t in trials) >= MIN_REST * len(trials)


def force_samples(trials: list[Trial]) -> tuple[list[np.ndarray], int]:
    """Per trial, the force's noise samples (rest minus its mean, or the late hold's residual from
    the drift and harmonics), and the pooled degrees of freedom."""
    rest = uses_rest(trials)
    out, dof = [], 0
    for t in trials:
        w = force_window(t, rest)
        if rest:
            r = t.force_N[w] - t.force_N[w].mean()
            d = r.size - 1
        else:
            r, d = _periodic_residual(t.time_s[w], t.force_N[w], t.frequency_hz)
        out.append(r)
        dof += d
    return out, dof


def force_noise(trials: list[Trial]) -> float:
    samples, dof = force_samples(trials)
    return _pooled(sum(float(r @ r) for r in samples), dof)


def estimate(trials: list[Trial]) -> tuple[float, float]:
    """(length noise mm, force noise N), from the data."""
    return length_noise(trials), force_noise(trials)
