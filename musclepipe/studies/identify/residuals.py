"""What the fit's residuals say: their autocorrelation, a covariance that holds when they are
correlated, and whether the model explains the data.

**Covariance.**  The sandwich A^-1 M A^-1 with A = J^T J (the whitened Jacobian, the weak fv
prior's rows included) and a meat that holds for noise correlated in time: per trial and
sensor, the residuals' autocovariances gamma_l = sum_t r_t r_{t-l} / n up to lag L, Bartlett
weighted, M = sum over trials and sensors of sum_{|l| <= L} (1 - |l| / (L + 1)) gamma_l
sum_t J_t J_{t-l}^T, plus the prior's P^T P.  That is the Newey-West (Bartlett HAC) estimator
with the noise taken as stationary within a trial.  Not the scores' own products
J_t r_t r_{t-l} J_{t-l}: those read the fit's projection (a fitted residual has its components
along J's columns removed, so near the samples that pin an unknown it is anti-correlated) and
understate the variance the more lags they sum; gamma_l, an average over all n samples, is off
by O(p / n).  Trials are independent (one sweep of the rig each), and the two sensors; within a
trial the samples need not be.  The bandwidth L is twice Andrews' (1991) AR(1) plug-in for the
Bartlett kernel, 2 x 1.1447 (alpha n)^(1/3), alpha = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2), with
rho the trial's lag-1 residual autocorrelation (the larger of its two sensors), and never below
Newey and West's 4 (n / 100)^(2/9): twice, to halve the taper's bias, -2 sum_l l rho^l / (L + 1)
of the long-run variance (-13 % at rho = 0.8, n = 1200 with Andrews' L), at the cost of a
noisier estimate, which the sum over trials and sensors averages.  With white residuals the sandwich is s^2 (J^T J)^-1 up to its sampling
noise (``--covariance iid`` keeps that one, max(1, SSR / (N - p)) as s^2).

**Fit check.**  The noise levels come from samples the model does not need (the clamped length
before the release; the force's late hold, or pre-stimulus rest); the test uses only the other
samples, so it is a comparison of two independent estimates of one variance.  Two statistics per
channel, each a z score against its distribution when the model is right and the noise is
stationary with the AR(1) autocorrelation measured on the noise samples themselves:

- *variance*: the mean squared whitened residual over the test samples, against 1;
- *low frequency*: the mean of the whitened residuals over blocks of ``BLOCK_S`` (longer where
  the noise is correlated: at least 5 correlation lengths), squared and summed over blocks, against
  its chi-square; a misfit is smooth in time, so it adds coherently within a block where the
  noise averages out, and the test's power grows with the number of blocks, i.e. with the data.

The fit passes when every z is below :data:`Z_MISFIT` (a one-sided 0.001 / 4 level: four
tests).  Correlated noise moves neither statistic (its autocorrelation is measured and allowed
for); a model error moves both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 1e-3  # a fit that is right fails the check once in a thousand data sets
Z_MISFIT = float(stats.norm.isf(ALPHA / 4))
BLOCK_S = 0.01  # the low-frequency test's shortest block
RHO_MAX = 0.97  # correlations above this are treated as this (a bandwidth that stays finite)
LAGS = (1, 2, 5, 10)  # autocorrelation lags reported


def autocorrelation(x: np.ndarray, lags=LAGS) -> np.ndarray:
    """Sample autocorrelation of x (its mean removed) at ``lags``."""
    x = np.asarray(x, float) - np.mean(x)
    d = float(x @ x)
    return np.array([float(x[k:] @ x[:-k]) / d if 0 < k < x.size and d > 0 else 0.0 for k in lags])


def pooled_rho(series: list[np.ndarray]) -> float:
    """Lag-1 autocorrelation pooled over series (each its own mean removed), clipped to [0, RHO_MAX]."""
    num = den = 0.0
    for s in series:
        s = np.asarray(s, float) - np.mean(s)
        num += float(s[1:] @ s[:-1])
        den += float(s @ s)
    return float(np.clip(num / den if den > 0 else 0.0, 0.0, RHO_MAX))


def bandwidth(n: int, rho: float) -> int:
    """Newey-West lags: twice Andrews' AR(1) plug-in for the Bartlett kernel (module doc), at least
    4 (n/100)^(2/9)."""
    rho = float(np.clip(rho, 0.0, RHO_MAX))
    alpha = 4 * rho ** 2 / ((1 - rho) ** 2 * (1 + rho) ** 2)
    L = max(2 * 1.1447 * (alpha * n) ** (1 / 3), 4 * (n / 100) ** (2 / 9))
    return int(min(np.ceil(L), n - 1))


def _pinv_active(A: np.ndarray, active: np.ndarray) -> np.ndarray:
    p = A.shape[0]
    inv = np.full((p, p), np.nan)
    a = np.flatnonzero(active)
    w, V = np.linalg.eigh(A[np.ix_(a, a)])
    keep = w > w.max() * 1e-20
    inv[np.ix_(a, a)] = (V[:, keep] / w[keep]) @ V[:, keep].T
    return inv


def sandwich(J: np.ndarray, r: np.ndarray, P: np.ndarray, trial_rows: list[tuple[np.ndarray, np.ndarray]],
             lags: list[int]) -> np.ndarray:
    """HAC covariance (module doc).  ``trial_rows``: per trial the row indices of its length and
    force residuals, sample for sample; ``lags``: the bandwidth per trial."""
    M = P.T @ P
    for rows, L in zip(trial_rows, lags):
        for idx in rows:
            M += _hac_meat(J[idx], r[idx], L)
    return _sandwich(J, P, M)


def _sandwich(J: np.ndarray, P: np.ndarray, M: np.ndarray) -> np.ndarray:
    """A^-1 M A^-1, A = J^T J + P^T P over the unknowns J or P reach (NaN rows/columns elsewhere)."""
    A = J.T @ J + P.T @ P
    active = (np.linalg.norm(J, axis=0) > 0) | (np.linalg.norm(P, axis=0) > 0)
    Ai = _pinv_active(A, active)
    Ai0 = np.nan_to_num(Ai)
    cov = Ai0 @ M @ Ai0
    cov[~np.isfinite(Ai)] = np.nan
    return cov


def _hac_meat(K: np.ndarray, u: np.ndarray, L: int) -> np.ndarray:
    """sum_{|l| <= L} (1 - |l| / (L + 1)) gamma_l sum_t K_t K_{t-l}^T, gamma_l the autocovariances of u."""
    n = u.size
    M = float(u @ u) / n * (K.T @ K)
    for l in range(1, min(L, n - 1) + 1):
        G = K[l:].T @ K[:-l]
        M += (1 - l / (L + 1)) * float(u[l:] @ u[:-l]) / n * (G + G.T)
    return M


def prais_winsten(x: np.ndarray, rho: float) -> np.ndarray:
    """The AR(1) innovations filter along axis 0: x_0 sqrt(1 - rho^2), then x_t - rho x_{t-1}."""
    y = np.array(x, dtype=float)
    y[1:] -= rho * np.asarray(x, dtype=float)[:-1]
    y[0] *= np.sqrt(1.0 - rho * rho)
    return y


def ar1_prewhiten(r: np.ndarray, J: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, K) = (D r, D^-T J) for the Prais-Winsten AR(1) filter D (rows u_0 = sqrt(1 - rho^2) r_0,
    u_t = r_t - rho r_{t-1}): then J^T Cov(r) J = K^T Cov(u) K for any Cov, and Cov(u) is
    sigma_u^2 I when r is AR(1) with coefficient rho."""
    from scipy.signal import lfilter

    u = prais_winsten(r, rho)
    K = lfilter([1.0], [1.0, -rho], J[::-1], axis=0)[::-1].copy()  # K_t = J_t + rho K_{t+1}
    K[0] /= np.sqrt(1.0 - rho * rho)
    return u, K


def prewhitened_sandwich(J: np.ndarray, r: np.ndarray, P: np.ndarray,
                         trial_rows: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, list[int]]:
    """The sandwich with an AR(1)-prewhitened Newey-West meat (Andrews and Monahan 1992), per
    trial and sensor: rho the series' lag-1 residual autocorrelation (|rho| <= RHO_MAX),
    u = D r its innovations (D the Prais-Winsten AR(1) filter: u_0 = sqrt(1 - rho^2) r_0,
    u_t = r_t - rho r_{t-1}), K = D^-T J (K_t = J_t + rho K_{t+1}, K_0 divided by
    sqrt(1 - rho^2)), and the meat K^T Cov(u) K by :func:`bandwidth`'s Bartlett window on u.
    Under AR(1) noise J^T Cov(r) J = K^T Cov(u) K exactly and u is white, so the window is short
    and its taper and truncation cost nothing; correlation that is not AR(1) is left in u, where
    the window still sees it.  Returns (covariance, the window's lags per trial)."""
    M = P.T @ P
    lags = []
    for rows in trial_rows:
        L_trial = 0
        for idx in rows:
            Jc, rc = J[idx], r[idx]
            rho = float(np.clip(autocorrelation(rc, (1,))[0], -RHO_MAX, RHO_MAX))
            u, K = ar1_prewhiten(rc, Jc, rho)
            # the window of the residuals themselves: correlation the AR(1) does not take (a
            # boxcar's, ending at its length) is left in u at those lags
            L = bandwidth(rc.size, max(0.0, rho, float(autocorrelation(u, (1,))[0])))
            L_trial = max(L_trial, L)
            M += _hac_meat(K, u, L)
        lags.append(L_trial)
    return _sandwich(J, P, M), lags


def ar1_mean_var(B: int, rho: float) -> float:
    """Variance of the mean of B consecutive samples of a unit-variance AR(1)."""
    k = np.arange(1, B)
    return float((B + 2 * np.sum((B - k) * rho ** k)) / B ** 2)


def _ratio_z(ratio: float, dof: float, rel_var: float) -> float:
    """The normal z of the same upper tail as ``ratio`` has in F(dof, 2 / rel_var): a mean square
    of ``dof`` (effective) degrees of freedom over an independently estimated scale whose
    relative variance is ``rel_var`` (0: the scale is known, chi-square(dof) / dof).  The F's own
    skew is kept: a normal approximation would fail right fits several times too often at the
    check's level (:data:`ALPHA`)."""
    ratio = max(ratio, 0.0)
    p = stats.f.sf(ratio, dof, 2.0 / rel_var) if rel_var > 0 else stats.chi2.sf(ratio * dof, dof)
    return float(stats.norm.isf(max(float(p), 1e-300)))


def _scale_variance(B: int, rho: float, n_noise: int | None, n_rho: int | None, est: float) -> float:
    """Relative variance of the low-frequency statistic's scale sigma^2 V(rho), V the variance of
    a B-block's mean (:func:`ar1_mean_var`), from the estimates' errors to first order.  An AR(1)'s
    estimated sigma^2 = tau^2 / (1 - rho^2) rises with its estimated rho, and so does V: when both
    come from the same n samples their errors add, Var(log sigma^2 V) = (2 + (2 rho / (1 - rho^2)
    + g)^2 (1 - rho^2)) / n with g = d log V / d rho (tau^2 and rho estimated independently, Var
    rho = (1 - rho^2) / n); rho alone estimated from n_rho samples: g^2 (1 - rho^2) / n_rho."""
    if n_rho is None:
        return est
    lo, hi = max(rho - 1e-4, 0.0), min(rho + 1e-4, 0.999)
    g = (np.log(ar1_mean_var(B, hi)) - np.log(ar1_mean_var(B, lo))) / (hi - lo)
    if n_noise is None:
        return g * g * (1 - rho * rho) / max(1, n_rho)
    a = 2 * rho / (1 - rho * rho)
    return (2 + (a + g) ** 2 * (1 - rho * rho)) / max(1, n_noise)


def kappa(rho: float) -> float:
    """Variance of the mean square of n unit-variance AR(1) Gaussian samples, times n / 2."""
    return (1 + rho ** 2) / (1 - rho ** 2)


@dataclass(frozen=True)
class ChannelCheck:
    """One channel's fit check: test samples, mean square, its z, blocks, low-frequency z."""

    channel: str
    noise_rho: float  # lag-1 autocorrelation of the noise samples
    n_test: int
    mean_square: float
    z_variance: float
    block: int  # samples per block
    n_blocks: int
    block_ratio: float  # the block statistic over its expectation
    z_low_frequency: float

    @property
    def ok(self) -> bool:
        return self.z_variance <= Z_MISFIT and self.z_low_frequency <= Z_MISFIT


def check_channel(channel: str, segments: list[np.ndarray], noise_rho: float, n_noise: int | None,
                  rate_hz: float, n_rho: int | None = None) -> ChannelCheck:
    """The two statistics (module doc) on the whitened test ``segments`` (each contiguous);
    ``n_noise``: the samples the noise level was estimated from (None: it was given); ``n_rho``:
    those ``noise_rho`` was estimated from (None: taken as exact; the same samples as the level's
    when both are given)."""
    rho = float(np.clip(noise_rho, 0.0, RHO_MAX))
    x = np.concatenate(segments) if segments else np.zeros(0)
    n = x.size
    ms = float(x @ x / n) if n else 1.0
    est = 0.0 if n_noise is None else 2 * kappa(rho) / max(1, n_noise)
    z_var = _ratio_z(ms, n / kappa(rho), est) if n else 0.0
    B = max(int(round(BLOCK_S * rate_hz)), int(np.ceil(5 * (1 + rho) / (1 - rho))))
    means = [s[i:i + B].mean() for s in segments for i in range(0, s.size - B + 1, B)]
    nb = len(means)
    if nb:
        V = ar1_mean_var(B, rho)
        ratio = float(np.sum(np.square(means))) / V / nb
        z_lf = _ratio_z(ratio, nb, _scale_variance(B, rho, n_noise, n_rho, est))
    else:
        ratio, z_lf = 1.0, 0.0
    return ChannelCheck(channel, rho, n, ms, float(z_var), B, nb, float(ratio), float(z_lf))
