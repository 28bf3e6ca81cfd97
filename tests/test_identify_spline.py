"""The spline form's knots chosen by leave-one-trial-out cross-validation
(musclepipe/studies/identify/splinecv.py): the linearised score against real refits, the choice on
truths with and without structure a coarse spline cannot take, and the CLI's record of it."""

import json

import numpy as np
import pytest
from scipy import optimize

from musclepipe.studies.identify import splinecv
from musclepipe.studies.identify.fvform import SplineForm
from musclepipe.studies.identify.synthetic import hill_curve
from musclepipe.model.relations import THESIS_RELATIONS

NODES, TABLE = THESIS_RELATIONS.fv[100]


def _trials(rng, truth, sigma, tops=(3.0, 4.5, 6.0, 7.5, 9.0, 10.5, 12.0), n=300):
    """Trials as a quick release gives them: a velocity sweeping from 0 towards its top (each
    trial its own) and back, fv read at it with white noise; per trial (velocities, data)."""
    out = []
    for top in tops:
        v = top * np.sin(np.linspace(0, np.pi, n)) ** 2 - 0.2
        out.append((v, truth(v) + rng.normal(0, sigma, n)))
    return out


def _fit(form, trials, sigma, x0=None):
    """Whitened least squares of the spline's steps with the weak prior (sd 1) identify uses;
    the least_squares result and the per-trial rows."""
    v = np.concatenate([t[0] for t in trials])
    y = np.concatenate([t[1] for t in trials])

    def fun(u):
        return np.concatenate([(form.at(u, v) - y) / sigma, u - form.x0])

    def jac(u):
        return np.vstack([form.gradient_at(u, v) / sigma, np.eye(u.size)])

    res = optimize.least_squares(fun, form.x0 if x0 is None else x0, jac=jac, bounds=(form.lower, form.upper),
                                 method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    rows, at = [], 0
    for t in trials:
        rows.append((np.arange(at, at + t[0].size),))
        at += t[0].size
    return res, rows, v.size


def _scores(form, trials, sigma):
    res, rows, nd = _fit(form, trials, sigma)
    hold = (res.x - form.lower <= 1e-9) | (form.upper - res.x <= 1e-9)
    return res, splinecv.loto(res.jac[:nd], res.fun[:nd], res.jac[nd:], res.fun[nd:], rows, hold)


def _choice(truth, seed, sigma=0.002):
    rng = np.random.default_rng(seed)
    trials = _trials(rng, truth, sigma)
    lo, hi = splinecv.shared_range([(t[0].min(), t[0].max()) for t in trials])
    sets = splinecv.candidate_knots(lo, hi, NODES)
    scores = [_scores(SplineForm(NODES, (NODES, TABLE), k), trials, sigma)[1] for k in sets]
    counted = splinecv.scored([(t[0].min(), t[0].max()) for t in trials])
    assert list(counted) == [True] * 6 + [False]  # the fastest trial alone reaches 12 cm/s
    best, _ = splinecv.choose(scores, counted)
    return splinecv.inside_count(sets[best], lo, hi), [float(np.sum(s[counted])) for s in scores]


def test_linearised_loto_matches_refits():
    """Each trial's prediction error from the one-step formula against a real refit without it
    (least squares to convergence, then trial k predicted): their excess over the full fit's
    residual agrees within 5 % on a curved (Hill) fv with 8 knots, on every trial the score
    counts (the fastest one, predicted by extrapolation, is not counted)."""
    rng = np.random.default_rng(5)
    sigma = 0.002
    trials = _trials(rng, lambda v: hill_curve(v, 45.0, 0.3, 1.4, 4.0), sigma)
    lo, hi = splinecv.shared_range([(t[0].min(), t[0].max()) for t in trials])
    knots = next(k for k in splinecv.candidate_knots(lo, hi, NODES) if splinecv.inside_count(k, lo, hi) == 8)
    form = SplineForm(NODES, (NODES, TABLE), knots)
    res, s = _scores(form, trials, sigma)
    counted = splinecv.scored([(t[0].min(), t[0].max()) for t in trials])
    for k, (v, y) in enumerate(trials):
        if not counted[k]:
            continue
        rest = trials[:k] + trials[k + 1:]
        refit, _, _ = _fit(form, rest, sigma, res.x)
        e = (form.at(refit.x, v) - y) / sigma
        rk = (form.at(res.x, v) - y) / sigma
        excess, linear = float(e @ e - rk @ rk), float(s[k] - rk @ rk)
        assert excess > 0.5  # leaving a trial out costs something measurable
        assert linear == pytest.approx(excess, rel=0.05), (k, linear, excess)


def test_cv_takes_more_knots_for_a_curved_fv():
    """A Hill fv (vmax 45 cm/s, a/F0 0.3: curved most near 0) at 0.2 % noise: 2 or 4 knots over
    0 ... 10 cm/s cannot follow it, so the choice is 8 or more."""
    n, totals = _choice(lambda v: hill_curve(v, 45.0, 0.3, 1.4, 4.0), seed=1)
    assert n >= 8, (n, totals)


def test_cv_keeps_few_knots_for_a_straight_fv():
    """fv linear in v (any knots fit it exactly, so more only add variance): over 6 seeds the
    fewest knots, 2, on at least 4 and 16 on none (the lowest score, not the fewest within one
    standard error, is kept: by chance a denser set sometimes scores lower)."""
    chosen = [_choice(lambda v: 1.0 - 0.06 * v, seed)[0] for seed in range(1, 7)]
    assert chosen.count(2) >= 4 and 16 not in chosen, chosen


def test_candidates_span_the_shared_range():
    """Knots evenly over what two trials explore, v = 0 always one, the prior's nodes beyond;
    spacing never below MIN_SPACING; a side explored less than that gets none."""
    sets = splinecv.candidate_knots(-0.15, 10.0, NODES)
    counts = [splinecv.inside_count(k, -0.15, 10.0) for k in sets]
    assert counts == [2, 4, 8, 16]
    for k in sets:
        k = np.array(k)
        assert 0.0 in k and np.all(np.diff(k) >= splinecv.MIN_SPACING - 1e-9)
        assert set(k[k < 0]) == {-44.0, -33.0, -22.0, -11.0, -5.5}
        assert set(k[k > 10.5]) == {11.0, 16.5, 22.0, 27.5, 33.0, 38.5, 44.0}
    assert splinecv.shared_range([(-1, 5), (-3, 9), (-2, 12)]) == (-2, 9)


def test_support_is_where_the_gradient_is_nonzero():
    """A step the form says the explored velocities do not depend on has a zero gradient there,
    and every other step a nonzero one."""
    form = SplineForm(NODES, (NODES, TABLE), splinecv.candidate_knots(-0.15, 10.0, NODES)[1])
    u = form.x0 + 0.01
    for lo, hi in ((-0.15, 10.0), (-6.0, 3.0), (-0.1, 18.0)):
        g = form.gradient_at(u, np.linspace(lo, hi, 4001))
        assert np.array_equal(np.abs(g).max(axis=0) > 1e-9, form.support(lo, hi)), (lo, hi)


def test_cli_writes_every_candidates_score(tmp_path):
    """``identify --fv-form spline`` on a continuous Hill muscle (the thesis protocol's lightest,
    middle and heaviest loads): summary.json and summary.txt carry every candidate's knots and
    score, the chosen one has the lowest, its knots are the fit's, the BIC's unknowns are its
    unknowns; the fit check passes and every identified node is within 3 sd of the truth."""
    from typer.testing import CliRunner

    from musclepipe.cli.main import app
    from musclepipe.studies.identify.synthetic import hill_muscle, thesis_trials
    from musclepipe.studies.identify.trials import to_frame

    rng = np.random.default_rng(7)
    muscle = hill_muscle(rng)[0]
    to_frame(thesis_trials(muscle, rng, fractions=(0.05, 0.2, 0.5, 0.95))).to_csv(tmp_path / "t.csv", index=False)
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["identify", str(tmp_path / "t.csv"), "--out", str(out), "--fv-form", "spline",
                                 "--starts", "1"])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    cv = summary["spline_cv"]
    assert len(cv) >= 3 and [c["knots"] for c in cv] == sorted(c["knots"] for c in cv)
    chosen = [c for c in cv if c["chosen"]]
    assert len(chosen) == 1 and chosen[0]["loto_cv"] == min(c["loto_cv"] for c in cv)
    assert summary["forms"][0]["unknowns"] == chosen[0]["unknowns"]
    text = (out / "summary.txt").read_text()
    assert text.count("spline_cv: ") == len(cv)
    assert "spline_knots_cm_s = " + ", ".join(f"{v:g}" for v in chosen[0]["knots_cm_s"]) in text
    assert summary["fit_ok"] is True
    import pandas as pd

    fv = pd.read_csv(out / "fv.csv")
    ok = fv.identified & (fv.velocity_cm_s != 0)
    assert ok.sum() >= 1
    truth = muscle.ratio_at(fv.velocity_cm_s[ok])
    sd = (fv.ci_high - fv.ci_low)[ok] / 2 / 1.959963984540054
    assert np.all(np.abs(fv.fv_ratio[ok] - truth) <= 3 * sd), (fv[ok], truth)


def test_prior_file_fixes_the_knots(tmp_path):
    """``knots_cm_s`` in a prior file's [fv] gives the spline its knots (no cross-validation)."""
    from musclepipe.studies.identify.fvform import make_form
    from musclepipe.studies.identify.prior import load_prior

    p = tmp_path / "prior.toml"
    p.write_text('[fv]\nform = "spline"\nknots_cm_s = [-5.5, 0, 2, 4, 8, 16.5]\n')
    prior = load_prior(p)
    assert prior.knots_cm_s == (-5.5, 0.0, 2.0, 4.0, 8.0, 16.5)
    form = make_form(prior.form, NODES, (NODES, TABLE), prior.knots_cm_s)
    assert list(form.knots) == [-5.5, 0.0, 2.0, 4.0, 8.0, 16.5]
