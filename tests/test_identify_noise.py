"""The noise levels' REML estimate and the fit check's false alarms on correlated noise alone
(musclepipe.studies.identify.noise, .residuals), in the thesis protocol's layout of
benchmarks/identify_check_null.py (which runs the same draws at length)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from musclepipe.studies.identify import noise
from musclepipe.studies.identify import residuals as rs

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from identify_check_null import HOLD_T, TRIALS, ar1 as _ar1, draw  # noqa: E402  (the layout and the draws)


def _spread(series, design):
    """The residual spread (dof-corrected) and its lag-1 correlation: what REML replaces."""
    res = [y - design @ np.linalg.lstsq(design, y, rcond=None)[0] for y in series]
    dof = sum(r.size - design.shape[1] for r in res)
    return float(np.sqrt(sum(r @ r for r in res) / dof)), rs.pooled_rho(res)


def test_reml_reads_ar1_noise_through_the_trend_columns():
    """At rho = 0.8 the late hold's residual spread reads low (the trend columns take the low
    frequencies where the noise has its power), and so does its correlation; REML does not."""
    rng = np.random.default_rng(20)
    A = noise._periodic_design(HOLD_T, 100.0)
    reml, naive = [], []
    for _ in range(40):
        ys = [_ar1(rng, 0.8, HOLD_T.size) for _ in range(TRIALS)]
        lv = noise.ar1_reml([(y, A) for y in ys])
        assert lv.dof == TRIALS * (HOLD_T.size - A.shape[1])
        reml.append((lv.sd, lv.rho))
        naive.append(_spread(ys, A))
    sd, rho = np.mean(reml, axis=0)
    assert sd == pytest.approx(1.0, abs=0.012) and rho == pytest.approx(0.8, abs=0.006)
    sd_naive, rho_naive = np.mean(naive, axis=0)
    assert sd_naive < 0.985 and rho_naive < 0.79  # the bias REML removes, larger than its tolerance


def test_reml_on_white_noise_and_on_none():
    rng = np.random.default_rng(21)
    ys = [rng.standard_normal(1000) * 2.5 + 7.0 for _ in range(TRIALS)]
    lv = noise.ar1_reml([(y, np.ones((y.size, 1))) for y in ys])
    sd, _ = _spread(ys, np.ones((1000, 1)))
    assert lv.rho < 0.02 and lv.sd == pytest.approx(sd, rel=0.01) and lv.sd == pytest.approx(2.5, rel=0.03)
    flat = noise.ar1_reml([(np.full(50, 3.0), np.ones((50, 1)))])
    assert (flat.sd, flat.rho, flat.dof) == (0.0, 0.0, 49)
    assert np.isnan(noise.ar1_reml([(np.ones(3), np.ones((3, 4)))]).sd)


def test_fit_check_false_alarms_on_correlated_noise_alone(rho=0.8):
    """The four statistics of a right model (noise alone) are close to standard normal in their
    upper tail (white noise: tests/test_identify_residuals.py): at rho = 0.8 the residual spread
    and a normal approximation failed about one right fit in 13 at the check's level (z > 3.48),
    and more than 10 % of z were above 2.33."""
    rng = np.random.default_rng(22)
    A = noise._periodic_design(HOLD_T, 100.0)
    z = [draw(rng, rho, A) for _ in range(200)]
    z = np.array(z)
    assert np.all(np.abs(z.mean(axis=0)) < 0.3)
    assert np.all(z.std(axis=0) < 1.15)
    assert np.all(np.mean(z > 2.326, axis=0) <= 0.04)  # 0.01 expected; 200 draws
    assert np.mean((z > rs.Z_MISFIT).any(axis=1)) <= 0.01
