"""The identify fit's residual statistics (musclepipe/studies/identify/residuals.py), on data whose
answer is known without the simulator: a linear regression with AR(1) errors for the HAC
sandwich, white and AR(1) noise with and without a smooth misfit for the fit check; and the
forms' evaluation (fvform.py)."""

import numpy as np
import pytest

from musclepipe.studies.identify import residuals as rs
from musclepipe.studies.identify.fvform import HillForm, NodeForm, SplineForm, dense_grid, hill
from musclepipe.studies.identify.trials import _ar1
from musclepipe.model.relations import THESIS_RELATIONS


def _regression(rng, rho, trials=7, n=1200):
    """y = 1 + 2 s + AR(1) noise (unit marginal sd) on a smooth regressor s, per trial; returns the
    Jacobian (samples x 2, both channels: the same regressor twice), the residuals at the
    least-squares fit, the per-trial rows and the fitted slope's error."""
    s = np.sin(np.linspace(0, 3, n))
    X = np.column_stack([np.ones(n), s])
    Js, rs_, rows, at = [], [], [], 0
    ys = []
    for _ in range(trials):
        for _ch in range(2):
            ys.append(1 + 2 * s + _ar1(rng.normal(0, 1, n), rho))
            Js.append(X)
        rows.append((np.arange(at, at + n), np.arange(at + n, at + 2 * n)))
        at += 2 * n
    J = np.vstack(Js)
    y = np.concatenate(ys)
    beta, *_ = np.linalg.lstsq(J, y, rcond=None)
    r = y - J @ beta
    return J, r, rows, beta[1] - 2.0


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_hac_sandwich_covers_under_ar1(rho):
    """Over 300 regressions with AR(1) errors the HAC interval of the slope covers the truth
    90-98 % of the time; the white-noise formula (J^T J)^-1 covers < 70 % at rho 0.8."""
    rng = np.random.default_rng(11)
    hits = iid_hits = 0
    reps = 300
    for _ in range(reps):
        J, r, rows, err = _regression(rng, rho)
        a = np.array([rs.autocorrelation(r[i])[0] for i, _ in rows])
        lags = [rs.bandwidth(i.size, max(0.0, float(v))) for (i, _), v in zip(rows, a)]
        cov = rs.sandwich(J, r, np.zeros((0, 2)), rows, lags)
        hits += abs(err) <= 1.96 * np.sqrt(cov[1, 1])
        iid = np.linalg.inv(J.T @ J) * (r @ r) / (r.size - 2)
        iid_hits += abs(err) <= 1.96 * np.sqrt(iid[1, 1])
    assert 0.90 <= hits / reps <= 0.98, hits / reps
    if rho:
        assert iid_hits / reps < 0.70, iid_hits / reps


def test_bandwidth_grows_with_correlation():
    assert rs.bandwidth(1200, 0.0) == 7  # Newey-West's 4 (n/100)^(2/9) rounded up
    assert 62 <= rs.bandwidth(1200, 0.8) <= 68  # 2 x Andrews: 2 x 1.1447 (alpha n)^(1/3) = 65.8
    assert rs.bandwidth(1200, 0.99) == rs.bandwidth(1200, rs.RHO_MAX)


def test_autocorrelation_of_ar1():
    x = _ar1(np.random.default_rng(2).normal(0, 1, 200_000), 0.5)
    assert rs.autocorrelation(x, (1, 2, 5)) == pytest.approx([0.5, 0.25, 0.5 ** 5], abs=0.01)
    assert rs.pooled_rho([x[:1000], x[1000:]]) == pytest.approx(0.5, abs=0.01)


def _segments(rng, rho, misfit=0.0, trials=7, n=200):
    t = np.arange(n) * 1e-3
    return [_ar1(rng.normal(0, 1, n), rho) + misfit * np.sin(2 * np.pi * t / 0.044 + j) for j in range(trials)]


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_fit_check_passes_noise_alone(rho):
    """White or AR(1) noise, the noise level estimated from 7 x 1000 other samples: no false
    alarm in 50 data sets (the level is 1e-3)."""
    rng = np.random.default_rng(int(rho * 10))
    for _ in range(50):
        noise = _ar1(rng.normal(0, 1, 7000), rho)
        scale = np.sqrt(np.mean(noise ** 2))  # the estimate, as the hold gives it
        segs = [s / scale for s in _segments(rng, rho)]
        c = rs.check_channel("length", segs, rs.pooled_rho([noise]), 7000, 1000.0)
        assert c.ok, c


@pytest.mark.parametrize("rho, amplitude", [(0.0, 0.6), (0.8, 1.2)])
def test_fit_check_catches_a_smooth_misfit(rho, amplitude):
    """A 44 ms oscillation (the post-release one's period) of ``amplitude`` noise sd on 7 x 200
    samples fails the check, every time in 20 data sets."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        noise = _ar1(rng.normal(0, 1, 7000), rho)
        c = rs.check_channel("length", _segments(rng, rho, amplitude), rs.pooled_rho([noise]), 7000, 1000.0)
        assert not c.ok, c


def test_forms_evaluate_anywhere():
    x, y = THESIS_RELATIONS.fv[100]
    table = NodeForm(x, (x, y))
    v = np.array([-30.0, 2.0, 5.5, 7.0, 50.0])
    assert np.allclose(table.at(table.x0, v), np.interp(v, x, y) * (v <= 44) + (v > 44) * (-0.0357 / 5.5 * 6))
    g = table.gradient_at(table.x0, v)
    e = np.zeros(table.x0.size)
    e[6] = 1e-3  # the 11 cm/s node (index 7 of the table, 6 of the unknowns)
    assert np.allclose(g @ e, table.at(table.x0 + e, v) - table.at(table.x0, v))
    h = HillForm()
    u = np.array([44.0, 0.3, 1.4, 4.0])
    # Hill's own form, (f + a)(v + b) = (1 + a) b with a = k, b = k vmax, against the form's
    assert h.at(u, [5.5, 11.0]) == pytest.approx((1.3 * 13.2) / (np.array([5.5, 11.0]) + 13.2) - 0.3)
    assert h.at(u, [-1e6])[0] == pytest.approx(1.4, abs=1e-4)
    assert np.max(np.abs(np.interp(dense_grid(0.5), h.nodes, h.ratios(u)) - hill(dense_grid(0.5), *u))) < 2e-4
    s = SplineForm(x, (x, y))
    vv = np.linspace(-60, 60, 2001)
    assert np.all(np.diff(s.at(s.x0 * np.linspace(0.5, 1.5, s.x0.size), vv)) <= 1e-12)  # decreasing
    assert s.at(s.x0, [0.0])[0] == 1.0
    assert s.at(s.x0, x) == pytest.approx(np.array(y), abs=1e-12)  # through the thesis table's nodes
