"""The AR(1)-prewhitened sandwich of ``identify --covariance prewhitened``
(musclepipe/studies/identify/residuals.py), on linear regressions whose exact covariance is known:
the filter's identity, and the interval's width and coverage under AR(1) and under noise that is
not AR(1), against the exact sandwich (X^T X)^-1 X^T Sigma X (X^T X)^-1."""

import numpy as np
import pytest
from scipy.signal import lfilter

from musclepipe.studies.identify import residuals as rs


def test_prewhitening_keeps_the_score_covariance_exactly():
    """J^T Sigma J = K^T (D Sigma D^T) K for any Sigma, and D Sigma D^T = sigma_u^2 I for AR(1)."""
    rng = np.random.default_rng(0)
    n, rho = 60, 0.7
    J = rng.normal(size=(n, 3))
    sigma = rho ** np.abs(np.subtract.outer(np.arange(n), np.arange(n))) / (1 - rho * rho)  # unit innovations
    D = np.eye(n) - rho * np.eye(n, k=-1)
    D[0, 0] = np.sqrt(1 - rho * rho)
    _, K = rs.ar1_prewhiten(np.zeros(n), J, rho)
    np.testing.assert_allclose(D @ sigma @ D.T, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(J.T @ sigma @ J, K.T @ K, rtol=1e-10)
    r = rng.normal(size=n)
    u, _ = rs.ar1_prewhiten(r, J, rho)
    np.testing.assert_allclose(u, D @ r, rtol=1e-12)


def _study(noise, acov, reps, seed, trials=7, n=1200):
    """Slope of y = 1 + 2 s + noise over ``trials`` x 2 series of n samples: the median estimated
    sd / the exact sd, and the coverage of the 95 % interval, for both sandwiches and for the
    exact sd on the same draws."""
    s = np.sin(np.linspace(0, 3, n))
    X = np.column_stack([np.ones(n), s])
    sigma = acov(np.abs(np.subtract.outer(np.arange(n), np.arange(n))))
    Ai = np.linalg.inv(2 * trials * X.T @ X)
    exact = np.sqrt((Ai @ (2 * trials * X.T @ sigma @ X) @ Ai)[1, 1])
    rng = np.random.default_rng(seed)
    out = {"hac": [[], []], "prewhitened": [[], []], "exact": [[], []]}
    J = np.vstack([X] * 2 * trials)
    rows = [(np.arange(2 * k * n, (2 * k + 1) * n), np.arange((2 * k + 1) * n, (2 * k + 2) * n)) for k in range(trials)]
    for _ in range(reps):
        y = np.concatenate([1 + 2 * s + noise(rng, n) for _ in range(2 * trials)])
        beta, *_ = np.linalg.lstsq(J, y, rcond=None)
        r, err = y - J @ beta, beta[1] - 2.0
        lags = [rs.bandwidth(n, max(0.0, float(max(rs.autocorrelation(r[i])[0], rs.autocorrelation(r[j])[0]))))
                for i, j in rows]
        covs = {"hac": rs.sandwich(J, r, np.zeros((0, 2)), rows, lags),
                "prewhitened": rs.prewhitened_sandwich(J, r, np.zeros((0, 2)), rows)[0],
                "exact": np.diag([0.0, exact ** 2])}
        for k, c in covs.items():
            sd = np.sqrt(c[1, 1])
            out[k][0].append(sd / exact)
            out[k][1].append(abs(err) <= 1.96 * sd)
    return {k: (float(np.median(v[0])), float(np.mean(v[1]))) for k, v in out.items()}


def _ar1_noise(rho):
    c = np.sqrt(1 - rho * rho)

    def noise(rng, n):
        z = rng.normal(size=n)
        return np.concatenate([z[:1], lfilter([c], [1.0, -rho], z[1:], zi=[rho * z[0]])[0]])

    return noise, lambda lag: rho ** lag


@pytest.mark.parametrize("rho", [0.8, 0.95])
def test_prewhitened_sandwich_is_the_exact_width_under_ar1(rho):
    """Within 3 % of the exact sd, where the Bartlett window alone falls short (its taper and
    truncation: 3-4 % at rho 0.8, 7 % at 0.95), and within 2 points of the exact interval's
    coverage on the same 200 regressions."""
    noise, acov = _ar1_noise(rho)
    res = _study(noise, acov, reps=200, seed=3)
    width, cover = res["prewhitened"]
    assert 0.97 <= width <= 1.03, res
    assert abs(cover - res["exact"][1]) <= 0.02, res
    assert res["hac"][0] < 0.975 and res["hac"][0] < width, res


def test_prewhitened_sandwich_holds_for_noise_that_is_not_ar1():
    """A moving average of 10 samples (correlation (10 - l)/10 up to lag 9, then none): the
    window on the innovations takes what the AR(1) filter leaves: within 10 % of the exact sd, and
    no less coverage than the exact interval's."""
    w = np.ones(10) / np.sqrt(10)

    def noise(rng, n):
        return lfilter(w, [1.0], rng.normal(size=n + 10))[10:]

    res = _study(noise, lambda lag: np.where(lag < 10, (10 - lag) / 10, 0.0), reps=100, seed=4)
    width, cover = res["prewhitened"]
    assert 0.90 <= width <= 1.10, res
    assert cover >= res["exact"][1] - 0.02, res
